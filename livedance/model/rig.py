"""Rigid bones for generated 3D poses: every bone keeps the length the training data gives it.

A network that emits joint positions lets bones stretch and shrink from frame to frame (the
shipped LSTM-SA's knees were off by 3 cm on average, its head by 4.5 cm). Motion-capture
skeletons do not do that, and a dancer whose shins change length does not look like a dancer.
``Rig`` fixes it after the network, the way a character rig does: it walks the skeleton's bone
tree from a root point outwards and places every child at ``parent + length * direction``,
where the direction is the one the network predicted for that bone and the length is the mean
length of that bone over the training split. The root stays where the network put it; only
lengths change, never directions, so the motion is the network's.

Virtual points (``Skeleton.virtual``, e.g. the middle of the shoulders) take part as points of the
tree. A virtual point whose member joints are not joined to it by bones (the mid-head between
``head_a`` and ``head_b``) gets implicit edges to its members; because a virtual point is the mean
of its members, the members' directions from it are exactly opposite and their mean lengths
equal, so after the projection it is still their mean and the bone between the members keeps
its mean length too. Joints outside the tree (the hidden hand-direction markers of ``dwm23``)
move rigidly with their nearest tree point.

A joint is the root plus the sum of the rescaled edges on its path, so a frame costs one matrix
product and a handful of numpy operations whatever the skeleton.

Only skeletons with a root trajectory (3D motion capture) get a rig: in 2D image keypoints the
apparent bone length changes with every turn out of the image plane, so fixed lengths would be
wrong there.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from livedance.errors import CheckpointError
from livedance.skeleton import Skeleton

_EPS = 1e-9


def _edges(skeleton: Skeleton) -> list[tuple[int, int]]:
    """Bones plus implicit edges from each virtual point to members no bone joins it to."""
    edges = [tuple(b) for b in skeleton.bones]
    J = skeleton.n_joints
    for v, (_, members) in enumerate(skeleton.virtual):
        p = J + v
        for m in members:
            if (p, m) not in edges and (m, p) not in edges:
                edges.append((p, m))
    return edges


class Rig:
    """Bone tree with fixed lengths; see the module docstring.

    Args:
        skeleton: the skeleton the rig belongs to.
        root: index of the point (joint or virtual) that stays where the network put it.
        edges: (parent, child) point pairs of the tree, parents before children.
        lengths: (n_edges,) length of every edge, in the skeleton's units.
        rest: (n_edges, D) unit direction of every edge in the mean pose, used when a
            predicted bone has no length.
        attached: (joint, tree point) pairs of joints outside the tree, moved with their point.

    A joint's position is the root's plus the sum of the (rescaled) edges on its path from the
    root, so ``apply`` is one matrix product whatever the skeleton.
    """

    def __init__(
        self,
        skeleton: Skeleton,
        root: int,
        edges: list[tuple[int, int]],
        lengths: np.ndarray,
        rest: np.ndarray,
        attached: tuple[tuple[int, int], ...] = (),
    ) -> None:
        n_points = len(skeleton.point_names)
        lengths = np.asarray(lengths, dtype=np.float64)
        rest = np.asarray(rest, dtype=np.float64)
        if len(lengths) != len(edges) or rest.shape != (len(edges), skeleton.dim):
            raise CheckpointError("rig edges, lengths and directions do not fit together")
        if not 0 <= root < n_points or any(
            not 0 <= i < n_points for e in (*edges, *attached) for i in e
        ):
            raise CheckpointError(f"rig points do not fit skeleton {skeleton.name}")
        self.skeleton = skeleton
        self.root = int(root)
        self.edges = [(int(p), int(c)) for p, c in edges]
        self.lengths = lengths
        self.rest = rest
        self.attached = tuple((int(j), int(p)) for j, p in attached)
        # path matrix: point i = root + sum of the edges (then attached offsets) leading to it
        links = self.edges + [(p, j) for j, p in self.attached]
        into: dict[int, int] = {}
        for e, (p, c) in enumerate(links):
            if p != self.root and p not in into:
                raise CheckpointError("rig edges are not in placement order")
            if c in into or c == self.root:
                raise CheckpointError("rig edges do not form a tree")
            into[c] = e
        paths = np.zeros((skeleton.n_joints, len(links)))
        for j in range(skeleton.n_joints):
            i = j
            while i != self.root:
                if i not in into:
                    raise CheckpointError(f"rig does not reach joint {skeleton.joint_names[j]}")
                e = into[i]
                paths[j, e] = 1.0
                i = links[e][0]
        self._paths = paths  # (J, E + A)
        self._parents = np.array([p for p, _ in links], dtype=np.intp)
        self._children = np.array([c for _, c in links], dtype=np.intp)
        self._n_rigid = len(self.edges)
        J = skeleton.n_joints
        virt = np.zeros((len(skeleton.virtual), J))
        for v, (_, members) in enumerate(skeleton.virtual):
            virt[v, list(members)] = 1.0 / len(members)
        self._virtual = virt  # (V, J): virtual point = mean of its members

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def apply(self, joints: np.ndarray) -> np.ndarray:
        """Joints (..., J, D) -> the same poses with every bone at its rig length (float32)."""
        x = np.asarray(joints, dtype=np.float64)
        if x.shape[-2:] != (self.skeleton.n_joints, self.skeleton.dim):
            raise ValueError(f"poses of shape {x.shape} do not fit skeleton {self.skeleton.name}")
        pts = np.concatenate([x, self._virtual @ x], axis=-2)  # (..., J+V, D)
        d = pts[..., self._children, :] - pts[..., self._parents, :]  # (..., E+A, D)
        k = self._n_rigid
        n = np.sqrt((d[..., :k, :] ** 2).sum(-1, keepdims=True))  # (..., E, 1)
        flat = n <= _EPS
        rigid = d[..., :k, :] * (self.lengths[:, None] / np.maximum(n, _EPS))
        if flat.any():  # a bone of zero length: take the mean pose's direction
            rigid = np.where(flat, self.rest * self.lengths[:, None], rigid)
        d[..., :k, :] = rigid
        out = pts[..., self.root : self.root + 1, :] + self._paths @ d  # (..., J, D)
        return out.astype(np.float32)

    def apply_torch(self, joints):
        """``apply`` for a torch tensor (..., J, D), differentiable (training's floor term sees
        the feet where the rig will put them)."""
        import torch

        x = joints
        virt = torch.as_tensor(self._virtual, dtype=x.dtype)
        pts = torch.cat([x, virt @ x], dim=-2)
        d = pts[..., self._children, :] - pts[..., self._parents, :]
        k = self._n_rigid
        lengths = torch.as_tensor(self.lengths, dtype=x.dtype)[:, None]
        n = (d[..., :k, :] ** 2).sum(-1, keepdim=True).clamp(min=_EPS**2).sqrt()
        d = torch.cat([d[..., :k, :] * (lengths / n), d[..., k:, :]], dim=-2)
        paths = torch.as_tensor(self._paths, dtype=x.dtype)
        return pts[..., self.root : self.root + 1, :] + paths @ d

    def to_dict(self) -> dict:
        """Plain form stored in checkpoints: the edges in placement order and their lengths."""
        return {
            "skeleton": self.skeleton.name,
            "root": self.root,
            "edges": [list(e) for e in self.edges],
            "lengths": [float(x) for x in self.lengths],
            "rest": [float(x) for x in self.rest.ravel()],
            "attached": [list(a) for a in self.attached],
        }

    @classmethod
    def from_dict(cls, d: dict, skeleton: Skeleton) -> Rig:
        """Inverse of ``to_dict``; checks that the rig fits ``skeleton``."""
        try:
            if d["skeleton"] != skeleton.name:
                raise CheckpointError(f"rig for skeleton {d['skeleton']}, not {skeleton.name}")
            edges = [(int(p), int(c)) for p, c in d["edges"]]
            rest = np.asarray(d["rest"], dtype=np.float64).reshape(len(edges), skeleton.dim)
            return cls(
                skeleton,
                int(d["root"]),
                edges,
                np.asarray(d["lengths"], dtype=np.float64),
                rest,
                tuple((int(j), int(p)) for j, p in d["attached"]),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise CheckpointError(f"unusable rig ({type(err).__name__}: {err})") from None


def _order(skeleton: Skeleton, root: int) -> tuple[list[tuple[int, int]], dict[int, int]]:
    """Tree edges (parent, child) in breadth-first order from ``root``, and each point's depth."""
    adj: dict[int, list[int]] = {}
    for a, b in _edges(skeleton):
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    depth = {root: 0}
    order: list[tuple[int, int]] = []
    queue = deque([root])
    while queue:
        p = queue.popleft()
        for c in sorted(adj.get(p, [])):
            if c not in depth:
                depth[c] = depth[p] + 1
                order.append((p, c))
                queue.append(c)
    return order, depth


def fit_rig(skeleton: Skeleton, poses: np.ndarray, mask: np.ndarray | None = None) -> Rig:
    """The rig of ``skeleton`` from training poses (N, J, D): mean length of every tree edge.

    The root is the point with the most edges (the mid-shoulders of ``dwm23``). Frames where an
    edge touches an undetected point (``mask`` False) do not count for that edge.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or len(poses) == 0:
        raise ValueError(f"need poses of shape (N, J, D) with N > 0, not {poses.shape}")
    edges = _edges(skeleton)
    degree: dict[int, int] = {}
    for a, b in edges:
        degree[a] = degree.get(a, 0) + 1
        degree[b] = degree.get(b, 0) + 1
    root = min(degree, key=lambda p: (-degree[p], p))
    order, depth = _order(skeleton, root)
    pts = skeleton.points(poses)  # (N, J+V, D)
    pmask = (
        np.ones(pts.shape[:2], bool)
        if mask is None
        else skeleton.point_mask(np.asarray(mask, bool))
    )
    mean_pose = np.array(
        [
            pts[pmask[:, i], i].mean(0) if pmask[:, i].any() else np.zeros(skeleton.dim)
            for i in range(pts.shape[1])
        ]
    )
    lengths, rest = [], []
    for p, c in order:
        ok = pmask[:, p] & pmask[:, c]
        if not ok.any():
            raise ValueError(f"no frame shows both ends of bone {p}-{c}")
        lengths.append(float(np.linalg.norm(pts[ok, c] - pts[ok, p], axis=-1).mean()))
        r = mean_pose[c] - mean_pose[p]
        rest.append(r / max(float(np.linalg.norm(r)), _EPS))
    # joints the tree does not reach follow their nearest tree point in the mean pose
    attached = []
    tree = sorted(depth)
    for j in range(skeleton.n_joints):
        if j not in depth:
            dist = [float(np.linalg.norm(mean_pose[j] - mean_pose[t])) for t in tree]
            attached.append((j, tree[int(np.argmin(dist))]))
    return Rig(skeleton, root, order, np.asarray(lengths), np.asarray(rest), tuple(attached))


def rig_for_training(skeleton: Skeleton, sequences) -> Rig | None:
    """The rig a model trained on ``sequences`` (``.poses``, ``.mask``) ships with, or None for
    skeletons without a root trajectory (2D keypoints; see the module docstring)."""
    if not skeleton.has_root:
        return None
    return fit_rig(
        skeleton,
        np.concatenate([s.poses for s in sequences]),
        np.concatenate([s.mask for s in sequences]),
    )


__all__ = ["Rig", "fit_rig", "rig_for_training"]
