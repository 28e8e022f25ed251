"""Feet on the floor: a causal floor estimate that puts the lowest foot on ``y = 0``, and legs
that bend to keep a foot from going through it.

The model (like the motion capture it learnt from) gives the root trajectory's height relative
to an unknown floor: in the shared sequences the lowest foot (root + joints) wanders between 4
and 45 cm, and generated dances float 11-22 cm up. Ballroom dancers do not jump, so at almost
every moment one foot carries the weight on the floor: the lowest foot point over a short span
of time *is* the floor.

``Grounder`` follows that floor frame by frame, causally (live and offline alike):

    floor_t = max(min(floor_{t-1} + (low_t - floor_{t-1}) * a, low_t), floor_{t-1} - drop)
    a = 1 - exp(-1 / (tau fps))

where ``low_t`` is the lowest foot point's height (ankles, heels, toes: root + joint) of frame
``t``. A floor that seems to rise (the data's drift, a heel lifting off) is followed with the
time constant ``tau`` (0.25 s), and a lower foot moves the floor down at once, but by at most
``drop`` (1 cm) a frame: so neither a step nor a landing foot shows as a jump of the body. A
foot that a frame puts further below the floor than that is **held on it by its leg** (two-bone
IK: the hip stays, the ankle, heel and toe rise together onto the floor, the knee bends in the
leg's own plane, thigh and shin keep their lengths). Real dances rarely need it (their floor
sinks slowly); a generated dance needs it where a landing foot comes down below the planted one
(a piece model's joins, ``livedance.model.pieces``). ``drop=None`` follows a lower foot at once
and never bends a leg (the floor of training data: ``train.ground_data``).

The first frame sets the floor. The grounded root is ``root - (0, floor_t, 0)``: its height is
the height of the root point (``center``, near the pelvis) above the floor, and ``root + joint``
is every joint's height above the floor. Only the height changes; the travel (x, z) is
untouched.

Skeletons without a root trajectory (2D ``coco18``) pass through unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from livedance.skeleton import Skeleton

FOOT_JOINTS = ("ankle_r", "heel_r", "toe_r", "ankle_l", "heel_l", "toe_l")  # aliases
LEGS = (("hip_r", "knee_r", ("ankle_r", "heel_r", "toe_r")),
        ("hip_l", "knee_l", ("ankle_l", "heel_l", "toe_l")))  # fmt: skip
TAU_S = 0.25  # seconds: how fast the floor follows a lowest foot that rises
DROP_M = 0.01  # metres: the most the floor sinks in one frame (0.25 m/s at 25 fps)
_EPS = 1e-6


def hold_leg(hip: np.ndarray, knee: np.ndarray, foot: np.ndarray, lift: float) -> tuple:
    """Two-bone IK: the foot points ``foot`` (n, 3; the ankle first) rise by ``lift`` metres
    together, the hip stays, the knee moves so that thigh and shin keep their lengths, in the
    plane of hip, knee and the raised ankle, on the side the knee bent to. Returns (knee (3,),
    foot (n, 3)). An ankle out of the leg's reach is brought to the nearest reachable point on
    the line from the hip (the foot then rises less)."""
    l1, l2 = float(np.linalg.norm(knee - hip)), float(np.linalg.norm(foot[0] - knee))
    foot = foot + np.array([0.0, lift, 0.0], foot.dtype)
    v = foot[0] - hip
    d = float(np.linalg.norm(v))
    if d < _EPS or l1 < _EPS or l2 < _EPS:
        return knee, foot
    u = v / d
    reach = min(max(d, abs(l1 - l2) + _EPS), l1 + l2 - _EPS)
    if reach != d:  # out of reach: move the whole foot along the line from the hip
        foot = foot + (u * (reach - d)).astype(foot.dtype)
        d = reach
    w = (knee - hip) - np.dot(knee - hip, u) * u  # the knee's bend, across the hip-ankle line
    n = float(np.linalg.norm(w))
    if n < _EPS:  # a straight leg: bend forward-ish, across the line in the vertical plane
        w = np.cross(np.cross(u, [0.0, 1.0, 0.0]), u)
        n = float(np.linalg.norm(w))
        if n < _EPS:
            return knee, foot
    a = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d)
    h = math.sqrt(max(l1 * l1 - a * a, 0.0))
    return (hip + a * u + h * w / n).astype(knee.dtype), foot


class Grounder:
    """Puts the lowest foot on the floor and holds every foot on or above it, one frame at a
    time (see the module docstring).

    Args:
        skeleton: the poses' skeleton; grounding applies when it has a root trajectory and
            the foot joints of ``FOOT_JOINTS``.
        fps: pose frames per second.
        tau: seconds the floor takes to follow a rising lowest foot (63%).
        drop: metres the floor may sink in one frame (a foot further down is held on it by
            its leg); None: any amount, at once, with no leg bent.
    """

    def __init__(
        self, skeleton: Skeleton, fps: float, tau: float = TAU_S, drop: float | None = DROP_M
    ) -> None:
        self.skeleton = skeleton
        self.active = skeleton.has_root and skeleton.dim == 3
        self._feet = [skeleton.index(n) for n in FOOT_JOINTS] if self.active else []
        self._legs = (
            [
                (skeleton.index(h), skeleton.index(k), [skeleton.index(f) for f in fs])
                for h, k, fs in LEGS
            ]
            if self.active
            else []
        )
        self.alpha = 1.0 - math.exp(-1.0 / (tau * float(fps)))
        self.drop = None if drop is None else float(drop)
        self.floor: float | None = None  # current floor height in the model's frame (m)
        self.held = 0  # frames in which a leg was bent to hold a foot on the floor

    def reset(self) -> None:
        """A new stream: the next frame sets the floor again."""
        self.floor = None

    def step(
        self, joints: np.ndarray, root: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """One frame: joints (J, 3) root-relative, root (3,) -> (joints, grounded root (3,)
        float32); the joints are the same array unless a leg was bent (then a copy)."""
        if not self.active or root is None:
            return joints, root
        root = np.asarray(root, np.float32)
        low = float(root[1] + np.min(np.asarray(joints)[self._feet, 1]))
        if not math.isfinite(low):
            return joints, root
        if self.floor is None:
            self.floor = low
        else:
            floor = min(self.floor + (low - self.floor) * self.alpha, low)
            if self.drop is not None:
                floor = max(floor, self.floor - self.drop)
            self.floor = floor
        if low < self.floor - _EPS:  # a foot below the floor: its leg holds it on it
            joints = self._hold(np.array(joints, np.float32), self.floor - float(root[1]))
        out = root.copy()
        out[1] -= self.floor
        return joints, out

    def _hold(self, joints: np.ndarray, floor: float) -> np.ndarray:
        """Bend each leg whose foot points go below ``floor`` (root-relative) onto it."""
        for hip, knee, foot in self._legs:
            lift = floor - float(joints[foot, 1].min())
            if lift > _EPS:
                joints[knee], joints[foot] = hold_leg(joints[hip], joints[knee], joints[foot], lift)
        self.held += 1
        return joints

    def run(
        self, joints: np.ndarray, root: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Many frames, continuing the stream: joints (T, J, 3), root (T, 3) -> (joints (T, J,
        3), root (T, 3)); the joints are the same array unless a leg was bent."""
        if not self.active or root is None:
            return joints, root
        held = self.held
        out = [self.step(j, r) for j, r in zip(joints, root)]
        roots = np.stack([r for _, r in out]).reshape(-1, 3)
        if self.held == held:
            return joints, roots
        return np.stack([j for j, _ in out]).astype(np.float32, copy=False), roots


def foot_heights(skeleton: Skeleton, joints: np.ndarray, root: np.ndarray) -> np.ndarray:
    """Height of the lowest foot point above ``y = 0`` per frame: (T, J, 3), (T, 3) -> (T,)."""
    feet = [skeleton.index(n) for n in FOOT_JOINTS]
    return np.asarray(root)[:, 1] + np.asarray(joints)[:, feet, 1].min(axis=1)
