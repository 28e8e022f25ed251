"""Rest in silence: a gate on the input level that eases the dancer into an idle sway when the
music stops and back into the dance when it returns.

The level is the music feature ``log_rms`` (log10 of the RMS of the analysis window, 93 ms of
audio; after ``--gain``), in dBFS: ``20 * log_rms``. A full-scale sine is -3 dBFS; a song
usually sits between -30 and -10 dBFS, a quiet room through a microphone below -55.

- The gate **opens** when two frames in a row (80 ms) are above the threshold (``--gate DB``,
  default ``DEFAULT_GATE_DB``), and **closes** when the level has stayed below the threshold
  minus ``HYSTERESIS_DB`` for ``CLOSE_HOLD_S`` (a pause between two phrases does not stop the
  dance).
- The model runs while the gate closes and opens; only what leaves it is eased. At rest
  (closed, fully eased) it pauses (``model_idle``), and its state goes back to what it was before
  the first quiet frame (``silence_begins``; ``Dancer.snapshot`` and ``restore``). So the silence
  never enters its state, its draws or its slow music context: when the music returns it dances
  on from where the music left it, as if the silence had been cut out of the song (a model that
  listened to seconds of silence would first have to hear its way back into the song, and a
  piece model would go on from the pieces it drew in the silence). Closing takes ``CLOSE_EASE_S`` (1 s): the pose goes from the dance to the pose the
  dancer had when the gate closed, with a smoothstep, and the travel on the floor slows to a
  stop. At rest the held pose sways: the body above the feet shifts ``SWAY_M`` sideways at
  ``SWAY_HZ`` (feet still, mean joint speed about 0.02 m/s). Opening takes ``OPEN_EASE_S``
  (0.75 s) back to the model's pose. The smoothstep starts and ends with zero speed, so no
  joint jumps when the gate switches.
- Measured (``tests/test_gate.py``, real songs through the model): within 2 s of silence the
  mean joint speed is below 0.1 m/s, within 1 s of music it is back to its dancing speed.

``--gate off`` passes every pose through untouched.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_GATE_DB = -50.0  # dBFS: below it, the input counts as silence
HYSTERESIS_DB = 3.0  # the gate closes below threshold - this
OPEN_FRAMES = 2  # frames above the threshold that open the gate
CLOSE_HOLD_S = 0.5  # seconds below the threshold before the gate closes
CLOSE_EASE_S = 1.0  # seconds from dancing to rest
OPEN_EASE_S = 0.75  # seconds from rest to dancing
SWAY_M = 0.02  # metres the upper body shifts sideways at rest
SWAY_HZ = 0.2  # sway cycles per second


def smoothstep(x: float) -> float:
    """0 -> 0, 1 -> 1, with zero slope at both ends."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def level_db(log_rms: float) -> float:
    """The feature ``log_rms`` (log10 RMS) as dBFS."""
    return 20.0 * float(log_rms)


class Gate:
    """The frame hook that rests the dancer in silence (see the module docstring).

    Args:
        fps: pose frames per second.
        level_index: index of ``log_rms`` in the feature vector.
        threshold_db: the gate's threshold in dBFS.
        up: index of the vertical axis of the joints (1: y up).
        side: (a, b) joint indices whose difference is the sideways direction of the sway
            (the hips), or None for no sway.
    """

    def __init__(
        self,
        fps: float,
        level_index: int,
        threshold_db: float = DEFAULT_GATE_DB,
        *,
        up: int = 1,
        side: tuple[int, int] | None = None,
    ) -> None:
        self.fps = float(fps)
        self.level_index = int(level_index)
        self.threshold_db = float(threshold_db)
        self.up = up
        self.side = side
        self.level_db = -120.0  # the last frame's input level
        self.open = True  # the gate starts open: the first frames dance
        self.weight = 1.0  # 1 dancing, 0 at rest (before the smoothstep)
        self._above = 0
        self._below = 0
        self._held: np.ndarray | None = None  # the pose the dancer rests in
        self._held_root_y = 0.0
        self._root_in: np.ndarray | None = None  # the model's previous root
        self._root_out: np.ndarray | None = None  # the root that left the gate last
        self._rest_t = 0.0  # seconds at (or towards) rest, for the sway

    @property
    def resting(self) -> bool:
        """True while the gate is closed or closing."""
        return not self.open

    def status(self) -> str:
        """The status line's part: the input level and the gate's state."""
        state = "open" if self.open else ("rest" if self.weight <= 0 else "closing")
        return f"level {max(self.level_db, -99.0):5.1f} dB (gate {self.threshold_db:g}: {state})"

    def model_idle(self, feat: np.ndarray) -> bool:
        """Whether the model may skip this frame: the gate is at rest and the frame is quiet (the
        first loud frame already steps the model, before the gate has opened)."""
        return (
            not self.open
            and self.weight <= 0.0
            and (level_db(feat[self.level_index]) <= self.threshold_db)
        )

    def silence_begins(self, feat: np.ndarray) -> bool:
        """Whether this frame is the first quiet one after the music (the gate would count it
        towards closing): the session keeps the model's state from before it, and goes back to
        it when the gate comes to rest (``PoseChain``)."""
        return self._below == 0 and level_db(feat[self.level_index]) < (
            self.threshold_db - HYSTERESIS_DB
        )

    def _update_state(self, db: float) -> None:
        if db > self.threshold_db:
            self._above += 1
            self._below = 0
        elif db < self.threshold_db - HYSTERESIS_DB:
            self._below += 1
            self._above = 0
        else:
            self._above = 0
        if not self.open and self._above >= OPEN_FRAMES:
            self.open = True
        elif self.open and self._below >= CLOSE_HOLD_S * self.fps:
            self.open = False

    def __call__(self, k: int, feat: np.ndarray, joints: np.ndarray, root):
        """One frame: the model's joints (J, D) and root (3,) | None -> what leaves the gate."""
        self.level_db = level_db(feat[self.level_index])
        was_dancing = self.weight >= 1.0
        self._update_state(self.level_db)
        if self.open:
            self.weight = min(1.0, self.weight + 1.0 / (OPEN_EASE_S * self.fps))
        else:
            self.weight = max(0.0, self.weight - 1.0 / (CLOSE_EASE_S * self.fps))
        joints = np.asarray(joints, np.float32)
        if was_dancing and self.weight < 1.0 or self._held is None:
            # the gate starts closing (or first frame): the rest pose is the pose of this moment
            self._held = joints.copy()
            self._held_root_y = float(root[1]) if root is not None else 0.0
            self._rest_t = 0.0
        out_root = self._root(root)
        if self.weight >= 1.0:
            return joints, out_root
        s = smoothstep(self.weight)  # 1 dancing, 0 at rest
        self._rest_t += 1.0 / self.fps
        rest = self._sway(self._held)
        out = (s * joints + (1.0 - s) * rest).astype(np.float32)
        if out_root is not None:
            out_root[1] = s * float(root[1]) + (1.0 - s) * self._held_root_y
        return out, out_root

    def _root(self, root):
        """The travel on the floor goes on at the eased speed; None passes through."""
        if root is None:
            return None
        root = np.asarray(root, np.float32)
        if self._root_in is None:
            self._root_in, self._root_out = root.copy(), root.copy()
            return root.copy()
        s = smoothstep(self.weight)
        step = root - self._root_in
        self._root_in = root.copy()
        out = self._root_out.copy()
        out[0] += s * step[0]
        out[2] += s * step[2]
        out[1] = root[1]
        self._root_out = out.copy()
        return out

    def _sway(self, pose: np.ndarray) -> np.ndarray:
        """The held pose with the body above the feet shifted sideways, slowly."""
        if self.side is None or pose.shape[1] < 3:
            return pose
        a, b = self.side
        d = pose[b] - pose[a]
        d[self.up] = 0.0
        n = float(np.linalg.norm(d))
        if not n > 1e-6:
            return pose
        y = pose[:, self.up]
        low, high = float(y.min()), float(y.max())
        lift = (y - low) / max(high - low, 1e-6)  # 0 at the feet, 1 at the head
        shift = SWAY_M * math.sin(2.0 * math.pi * SWAY_HZ * self._rest_t)
        return pose + (lift * shift)[:, None] * (d / n)[None, :]
