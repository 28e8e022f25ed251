"""Dance metrics on numpy pose arrays: the paper's cosine similarity, beat alignment, FID, health.

All functions take poses of shape ``(T, J, D)`` in skeleton units (metres for dwm23) and a frame
rate where time matters. Nothing here needs torch or scipy.

The paper's similarity (Qi, Liu and Sun 2019, Table 2):

- **M1**: per frame, the mean distance of the joints to the centre point (the centroid of the
  joints in that frame), a curve of length ``T``.
- **M2**: per frame and joint, the displacement since the previous frame, ``(T - 1, J)``.
- The similarity of two dances under a metric is the cosine of their flattened metric arrays
  (cut to the shorter one); a mix ``a`` is ``a * cos(M1) + (1 - a) * cos(M2)``.
- **cosA** compares a generated dance with the real dance of the same music, **cosB** with the
  real dances of the other songs (mean over them), and **scoreRatio** = cosA / cosB.

The field's metrics (Bailando, FACT): beat alignment score with sigma = 50 ms, Frechet distances
of kinetic and geometric features over windows (FID_k, FID_g), and diversity. Motion health:
mean joint speed, bone-length error and jitter (mean jerk).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from livedance.skeleton import Skeleton

MIX_WEIGHTS: tuple[float, ...] = (0.5, 0.7, 0.9)
BEAT_SIGMA_S: float = 0.05  # Bailando / FACT: 50 ms tolerance of the beat alignment score
SPEED_SMOOTH_S: float = 5.0 / 60.0  # Bailando smooths joint speed with a 5-frame Gaussian at 60 fps


def _check_poses(poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3:
        raise ValueError(f"poses must have shape (T, J, D), got {poses.shape}")
    return poses


# ---------------------------------------------------------------------------------------------
# The paper's M1 / M2 and cosine similarity


def m1(poses: np.ndarray) -> np.ndarray:
    """Mean distance of the joints to the centre point (their centroid), per frame.

    Args:
        poses: ``(T, J, D)`` joint positions.

    Returns:
        ``(T,)`` distances in skeleton units.
    """
    poses = _check_poses(poses)
    centre = poses.mean(axis=1, keepdims=True)  # (T, 1, D)
    return np.linalg.norm(poses - centre, axis=-1).mean(axis=1)


def m2(poses: np.ndarray) -> np.ndarray:
    """Displacement of every joint between consecutive frames: ``(T, J, D)`` -> ``(T - 1, J)``."""
    poses = _check_poses(poses)
    return np.linalg.norm(np.diff(poses, axis=0), axis=-1)


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    """Cosine similarity of two arrays flattened, after cutting both to the shorter first axis.

    Two all-zero arrays are identical (1.0); one all-zero array against another is 0.0.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    n = min(len(a), len(b))
    a = a[:n].ravel()
    b = b[:n].ravel()
    # elementwise sums, not BLAS: no thread start-up cost for these small vectors
    na, nb = math.sqrt(float((a * a).sum())), math.sqrt(float((b * b).sum()))
    if na == 0.0 and nb == 0.0:
        return 1.0
    if na == 0.0 or nb == 0.0:
        return 0.0
    return float((a * b).sum()) / (na * nb)


def _similarity_of(
    g: tuple[np.ndarray, np.ndarray], t: tuple[np.ndarray, np.ndarray]
) -> dict[str, float]:
    c1 = cosine(g[0], t[0])
    c2 = cosine(g[1], t[1])
    out = {"M2": c2, "M1": c1}
    for a in MIX_WEIGHTS:
        out[f"a={a}"] = a * c1 + (1.0 - a) * c2
    return out


def similarity(generated: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """The paper's similarity of two dances under M2, M1 and the mixes in ``MIX_WEIGHTS``.

    Returns:
        ``{"M2": cos, "M1": cos, "a=0.5": ..., "a=0.7": ..., "a=0.9": ...}``.
    """
    return _similarity_of((m1(generated), m2(generated)), (m1(truth), m2(truth)))


@dataclass(frozen=True)
class ScoreRow:
    """cosA, cosB and scoreRatio of one metric over a set of dances."""

    cos_a: float
    cos_b: float

    @property
    def ratio(self) -> float:
        return self.cos_a / self.cos_b if self.cos_b else float("nan")


def score_table(
    generated: Sequence[np.ndarray], truths: Sequence[np.ndarray]
) -> dict[str, ScoreRow]:
    """The paper's Table 2 cells for a set of songs.

    Args:
        generated: one dance per song, ``(T_i, J, D)``.
        truths: the real dance of the same songs, in the same order.

    Returns:
        Per metric name (as in :func:`similarity`): mean cosA over songs (generated vs its own
        song's real dance), mean cosB (generated vs the real dances of every other song), and
        their ratio. With a single song cosB is NaN.
    """
    if len(generated) != len(truths) or not generated:
        raise ValueError(
            f"need one real dance per generated dance, got {len(generated)} and {len(truths)}"
        )
    gen = [(m1(g), m2(g)) for g in generated]
    tru = [(m1(t), m2(t)) for t in truths]
    names = ["M2", "M1"] + [f"a={a}" for a in MIX_WEIGHTS]
    own: dict[str, list[float]] = {k: [] for k in names}
    other: dict[str, list[float]] = {k: [] for k in names}
    for i, g in enumerate(gen):
        for k, v in _similarity_of(g, tru[i]).items():
            own[k].append(v)
        rows = [_similarity_of(g, t) for j, t in enumerate(tru) if j != i]
        for k in names:
            if rows:
                other[k].append(float(np.mean([r[k] for r in rows])))
    return {
        k: ScoreRow(float(np.mean(own[k])), float(np.mean(other[k])) if other[k] else np.nan)
        for k in names
    }


# ---------------------------------------------------------------------------------------------
# Speed, beats and the beat alignment score


def joint_speed(poses: np.ndarray, fps: float) -> np.ndarray:
    """Mean joint speed per frame in units per second, ``(T,)``; frame 0 repeats frame 1."""
    poses = _check_poses(poses)
    if len(poses) < 2:
        return np.zeros(len(poses))
    speed = m2(poses).mean(axis=1) * fps
    return np.concatenate([speed[:1], speed])


def gaussian_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter of a 1D signal (sigma in samples, edges reflected); sigma 0 copies."""
    x = np.asarray(x, dtype=np.float64)
    if sigma <= 0 or len(x) < 2:
        return x.copy()
    radius = int(np.ceil(4 * sigma))
    t = np.arange(-radius, radius + 1)
    kernel = np.exp(-0.5 * (t / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(x, radius, mode="reflect" if len(x) > radius else "edge")
    return np.convolve(padded, kernel, mode="valid")


def local_minima(x: np.ndarray) -> np.ndarray:
    """Indices of strict local minima of a 1D signal (lower than both neighbours).

    A flat run counts once, at its first frame, when the signal rises after it and fell before
    it. End points never count.
    """
    x = np.asarray(x, dtype=np.float64)
    out = []
    i = 1
    while i < len(x) - 1:
        if x[i] < x[i - 1]:
            j = i
            while j + 1 < len(x) and x[j + 1] == x[i]:
                j += 1
            if j + 1 < len(x) and x[j + 1] > x[i]:
                out.append(i)
            i = j + 1
        else:
            i += 1
    return np.asarray(out, dtype=int)


def motion_beats(poses: np.ndarray, fps: float, smooth_s: float = SPEED_SMOOTH_S) -> np.ndarray:
    """Frames of the kinematic beats: local minima of the smoothed mean joint speed."""
    return local_minima(gaussian_smooth(joint_speed(poses, fps), smooth_s * fps))


def music_beats(features: np.ndarray, beat_index: int) -> np.ndarray:
    """Frames where the features' 'beat' dimension is set (aubio tempo fired on that frame)."""
    features = np.asarray(features)
    return np.flatnonzero(features[:, beat_index] > 0.5)


def beat_alignment(
    music: np.ndarray, motion: np.ndarray, fps: float, sigma_s: float = BEAT_SIGMA_S
) -> float:
    """Beat alignment score: mean over music beats of exp(-d^2 / (2 sigma^2)).

    ``d`` is the distance from a music beat to the nearest motion beat. A dance with no motion
    beat (a still pose) scores 0; with no music beat the score is NaN.

    Args:
        music: frame indices of the music beats.
        motion: frame indices of the motion beats.
        fps: frames per second (converts ``sigma_s`` to frames).
        sigma_s: tolerance in seconds.
    """
    music = np.asarray(music, dtype=np.float64)
    motion = np.asarray(motion, dtype=np.float64)
    if music.size == 0:
        return float("nan")
    if motion.size == 0:
        return 0.0
    d = np.abs(music[:, None] - motion[None, :]).min(axis=1) / fps  # seconds
    return float(np.mean(np.exp(-(d**2) / (2 * sigma_s**2))))


# ---------------------------------------------------------------------------------------------
# Feature distributions: kinetic / geometric features, Frechet distance, diversity


def _windows(n: int, size: int, hop: int) -> list[slice]:
    if n < size:
        return [slice(0, n)] if n >= 4 else []
    return [slice(s, s + size) for s in range(0, n - size + 1, hop)]


def kinetic_features(
    poses: np.ndarray, fps: float, window_s: float = 4.0, hop_s: float = 2.0
) -> np.ndarray:
    """Per window and joint: mean speed, speed spread, mean acceleration, vertical speed.

    Returns:
        ``(n_windows, 4 * J)``; a sequence shorter than one window gives one row (or none
        under 4 frames).
    """
    poses = _check_poses(poses)
    rows = []
    for w in _windows(len(poses), int(round(window_s * fps)), int(round(hop_s * fps))):
        p = poses[w]
        vel = np.diff(p, axis=0) * fps  # (t-1, J, D)
        acc = np.diff(vel, axis=0) * fps  # (t-2, J, D)
        speed = np.linalg.norm(vel, axis=-1)
        vert = np.abs(vel[..., 1]) if p.shape[-1] > 1 else speed
        rows.append(
            np.concatenate(
                [speed.mean(0), speed.std(0), np.linalg.norm(acc, axis=-1).mean(0), vert.mean(0)]
            )
        )
    return np.asarray(rows).reshape(len(rows), 4 * poses.shape[1])


def end_points(skeleton: Skeleton) -> list[int]:
    """Joints that end a bone chain (used in one bone only), then the most connected joint."""
    degree = np.zeros(len(skeleton.point_names), dtype=int)
    for a, b in skeleton.bones:
        degree[a] += 1
        degree[b] += 1
    ends = [j for j in range(skeleton.n_joints) if degree[j] == 1]
    hub = int(np.argmax(degree[: skeleton.n_joints]))
    return ends + [hub]


def geometric_features(
    poses: np.ndarray, skeleton: Skeleton, fps: float, window_s: float = 4.0, hop_s: float = 2.0
) -> np.ndarray:
    """Per window: mean and spread of the distances between every pair of :func:`end_points`.

    Returns:
        ``(n_windows, 2 * P)`` with ``P`` the number of end-point pairs.
    """
    poses = _check_poses(poses)
    idx = end_points(skeleton)
    ia, ib = np.triu_indices(len(idx), k=1)
    pts = poses[:, idx]
    dist = np.linalg.norm(pts[:, ia] - pts[:, ib], axis=-1)  # (T, P)
    rows = [
        np.concatenate([dist[w].mean(0), dist[w].std(0)])
        for w in _windows(len(poses), int(round(window_s * fps)), int(round(hop_s * fps)))
    ]
    return np.asarray(rows).reshape(len(rows), 2 * len(ia))


def sqrtm_psd(m: np.ndarray) -> np.ndarray:
    """Square root of a symmetric positive semi-definite matrix (negative eigenvalues clip to 0)."""
    m = (np.asarray(m, dtype=np.float64) + np.asarray(m, dtype=np.float64).T) / 2
    w, v = np.linalg.eigh(m)
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def frechet_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Frechet distance of Gaussians fitted to two sets of feature rows ``(n, F)``.

    ``|mu_x - mu_y|^2 + tr(S_x + S_y - 2 (S_x^1/2 S_y S_x^1/2)^1/2)``, using symmetric
    eigen-decompositions only. Each set needs at least two rows.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1] or len(x) < 2 or len(y) < 2:
        raise ValueError(f"need two (n >= 2, F) feature sets of equal F, got {x.shape}, {y.shape}")
    mu = x.mean(0) - y.mean(0)
    sx = np.atleast_2d(np.cov(x, rowvar=False))
    sy = np.atleast_2d(np.cov(y, rowvar=False))
    rx = sqrtm_psd(sx)
    cross = np.trace(sqrtm_psd(rx @ sy @ rx))
    return float(max(mu @ mu + np.trace(sx) + np.trace(sy) - 2 * cross, 0.0))


def normalise_like(reference: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    """Standardise feature sets by the mean and spread of ``reference`` (constant dims keep 1)."""
    mean = reference.mean(0)
    std = reference.std(0)
    std = np.where(std > 1e-12, std, 1.0)
    return [(a - mean) / std for a in (reference, *others)]


def diversity(features: np.ndarray) -> float:
    """Mean Euclidean distance over all pairs of rows (one row per generated dance)."""
    features = np.asarray(features, dtype=np.float64)
    if len(features) < 2:
        return float("nan")
    d = np.linalg.norm(features[:, None] - features[None, :], axis=-1)
    ia, ib = np.triu_indices(len(features), k=1)
    return float(d[ia, ib].mean())


# ---------------------------------------------------------------------------------------------
# Motion health


def bone_length_error(poses: np.ndarray, truth: np.ndarray, skeleton: Skeleton) -> float:
    """Mean relative deviation of bone lengths from the real dance's mean bone lengths.

    0.1 means bones are on average 10% off. Compare with the same number for the real dance
    itself (markers are not rigid: about 1-20% per bone in Dance-with-Melody).
    """
    ref = skeleton.bone_lengths(_check_poses(truth)).mean(0)  # (B,)
    ref = np.where(ref > 1e-9, ref, 1e-9)
    got = skeleton.bone_lengths(_check_poses(poses))
    return float(np.mean(np.abs(got - ref) / ref))


def jitter(poses: np.ndarray, fps: float) -> float:
    """Mean jerk magnitude (third time derivative of the joints) in units per second cubed."""
    poses = _check_poses(poses)
    if len(poses) < 4:
        return 0.0
    jerk = np.diff(poses, n=3, axis=0) * fps**3
    return float(np.linalg.norm(jerk, axis=-1).mean())


def freeze_fraction(poses: np.ndarray, fps: float, threshold: float = 0.05) -> float:
    """Fraction of frames whose mean joint speed is below ``threshold`` units per second."""
    return float(np.mean(joint_speed(poses, fps) < threshold))


# ---------------------------------------------------------------------------------------------
# Rank agreement (how well a learned score orders pairs)


def ranks(x: np.ndarray) -> np.ndarray:
    """Ranks from 1, ties sharing their average rank."""
    x = np.asarray(x, dtype=np.float64)
    order = np.argsort(x, kind="mergesort")
    r = np.empty(len(x))
    r[order] = np.arange(1, len(x) + 1)
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=r)
    return sums[inverse] / counts[inverse]


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation (Pearson correlation of the tie-averaged ranks)."""
    rx, ry = ranks(x), ranks(y)
    rx -= rx.mean()
    ry -= ry.mean()
    den = np.sqrt((rx @ rx) * (ry @ ry))
    return float(rx @ ry / den) if den else float("nan")


def _pair_signs(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ia, ib = np.triu_indices(len(x), k=1)
    return np.sign(x[ia] - x[ib]), np.sign(y[ia] - y[ib])


def kendall_tau(x: np.ndarray, y: np.ndarray) -> float:
    """Kendall's tau-b (ties in either variable handled)."""
    sx, sy = _pair_signs(np.asarray(x, float), np.asarray(y, float))
    den = np.sqrt(np.count_nonzero(sx) * np.count_nonzero(sy))
    return float((sx * sy).sum() / den) if den else float("nan")


def pairwise_accuracy(score: np.ndarray, label: np.ndarray) -> float:
    """Of all pairs with different labels, the fraction the score orders the same way.

    A tie in the score counts as half right, so a constant score gets 0.5.
    """
    ss, sl = _pair_signs(np.asarray(score, float), np.asarray(label, float))
    keep = sl != 0
    if not keep.any():
        return float("nan")
    agree = ss[keep] * sl[keep]
    return float(np.mean((agree > 0) + 0.5 * (agree == 0)))
