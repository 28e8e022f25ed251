"""Training: ``livedance train --data DIR --arch lstm-sa [--config configs/NAME.toml] [--out PATH]``.

The model is trained on unrolled chunks of ``chunk`` frames with its decoder state carried
through the chunk. Auto-conditioning (Li et al., acLSTM): after ``warmup_epochs`` of teacher
forcing, the fed-back pose alternates between ``teacher_frames`` frames of ground truth and
``free_frames`` frames of the model's own output (at a random phase per batch), with Gaussian
noise on every fed-back pose; a rollout schedule (``free_frames_end``, ``chunk_end``,
``grow_epochs``) lengthens the free-running stretches and the chunks epoch by epoch, as Dance
Revolution's curriculum does; with ``burn_in`` every chunk after the warm-up starts from the
state the network reaches dancing the ``burn_in`` frames before it on its own (no gradient), so
it learns from the states of long streams, not only from fresh ones; with ``carry_chunks`` every
batch row dances that many consecutive chunks of one song, the state after each carried on to
the next (``ChunkStreams``: the states of a stream tens of seconds in, at no extra cost). The
loss is MSEM (masked MSE) of the pose channels, plus ``velocity_weight`` x the MSEM of their
frame-to-frame differences, plus ``speed_weight`` x the relative error of each channel's mean
speed over the chunk (the change over ``speed_lag`` frames; direction-free: a frozen mean pose
cannot hide in it), plus ``bone_weight`` x the relative bone-length error (``BoneLoss``), plus
``rhythm_weight`` x the error of how the joint speed repeats over the chunk (``RhythmLoss``: its
autocorrelation, the metre), plus ``accel_weight`` x the speed term one derivative up
(``accel_error``: neither jerkier nor smoother than the dance), plus ``band_weight`` x the error
of the velocity's amplitude per frequency band (``band_error``: no tremble for speed), plus
``floor_weight`` x the lowest foot point's vertical change beyond 1 cm a frame, on the feet
where the rig puts them (``FloorLoss``: the supporting foot stays on the floor), plus
``envelope_weight`` x the band error of the mean joint speed's fluctuation (``EnvelopeLoss``: the
speed swells and ebbs as the dance's does), plus
``style_weight`` x a frozen genre critic's cross-entropy on the chunk against its song's genre
(``livedance.train.style``: fitted on the training songs' real motion before the first epoch;
training batches only, validation measures the rest).
Adam, validation loss per epoch, early stopping on it (best weights kept), a time cap.
Statistics for normalisation come from the training split only and go into the checkpoint.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from livedance.atomic import atomic_path, check_writable_dir
from livedance.errors import ConfigError, DataError
from livedance.features import FeatureConfig
from livedance.model.checkpoint import Normalisation, save_checkpoint
from livedance.model.ground import FOOT_JOINTS, Grounder
from livedance.model.network import (
    DanceModel,
    ModelConfig,
    count_parameters,
    masked_mse,
    speed_error,
)
from livedance.model.pieces import (
    fit_pieces,
    genre_leans,
    genre_pace_references,
    join_mask,
    pace_reference,
    pace_weights,
    piece_genres,
    piece_phases,
    piece_speeds,
    piece_transitions,
    window_pieces,
)
from livedance.model.poses import encode_poses, pose_channel_names
from livedance.model.rig import Rig, rig_for_training
from livedance.model.sampling import (
    context_indices,
    fit_genre_estimator,
    genre_prior_bias,
    music_context,
    song_contexts,
)
from livedance.skeleton import Skeleton
from livedance.train.augment import fresh_starts, level_offsets, stretch_features
from livedance.train.clock import tempo_tables
from livedance.train.config import POSE_TERM_WEIGHTS, RunConfig, TrainConfig
from livedance.train.style import StyleCritic, autocorrelation, joint_speeds

STD_FLOOR = 1e-3


@dataclass
class Prepared:
    """One sequence as normalised tensors."""

    name: str
    features: torch.Tensor  # (T, F)
    poses: torch.Tensor  # (T, P)
    mask: torch.Tensor  # (T, P) bool
    genre: str = "?"
    labels: torch.Tensor | None = None  # (T,) long: a piece model's, ``with_piece_labels``


class Chunks(NamedTuple):
    """A batch of chunks of ``Prepared`` sequences: (B, L, F), (B, L, P), (B, L, P) bool, with
    genre ids the chunks' genre labels (B,) (else None), and where each chunk starts (the
    sequence and its frame) for ``chunk_labels``."""

    features: torch.Tensor
    poses: torch.Tensor
    mask: torch.Tensor
    genre: torch.Tensor | None
    starts: list[tuple[Prepared, int]]


def with_piece_labels(model: DanceModel, data: list[Prepared]) -> list[Prepared]:
    """``data`` with each sequence's piece labels (``DanceModel.piece_labels`` of the whole
    sequence), so that a training step cuts a chunk's from them (``chunk_labels``) rather than
    finding them again at every step (0.16 s of a batch's 1.1-1.3 s with the shipped recipe)."""
    with torch.no_grad():
        return [
            dataclasses.replace(d, labels=model.piece_labels(d.poses[None], d.mask[None])[0])
            for d in data
        ]


def chunk_labels(starts: list[tuple[Prepared, int]], length: int, n: int) -> torch.Tensor | None:
    """(B, ``length``) long: the labels ``DanceModel.piece_labels`` gives the chunks of
    ``length`` frames at ``starts`` (pieces of ``n`` frames), cut from their sequences' own
    (``with_piece_labels``; the same labels, tests/test_pieces.py): -1 at a chunk's first frame
    and its last ``n``, whose windows leave it. None where a sequence has none."""
    if any(d.labels is None for d, _ in starts):
        return None
    out = torch.full((len(starts), length), -1, dtype=torch.long)
    if length > n:
        for row, (d, s) in enumerate(starts):
            out[row, 1 : length - n + 1] = d.labels[s + 1 : s + length - n + 1]
    return out


@dataclass
class TrainResult:
    model: DanceModel
    norm: Normalisation
    history: dict[str, list[float]]
    best_epoch: int
    epochs_run: int
    seconds: float
    stopped: str
    rig: Rig | None = None  # bone lengths of the training split (3D skeletons with a root)


class BoneLoss:
    """Squared relative error of every bone's length against the true frame's, masked.

    Works on normalised pose channels (B, T, P): joints are denormalised, virtual points (means
    of joints) and bones are one linear map, so it is differentiable end to end. A bone counts
    only where every joint it depends on was detected.
    """

    def __init__(self, skeleton: Skeleton, norm: Normalisation) -> None:
        J, D = skeleton.n_joints, skeleton.dim
        a = np.zeros((len(skeleton.point_names), J), np.float32)
        a[:J, :J] = np.eye(J)
        for v, (_, idx) in enumerate(skeleton.virtual):
            a[J + v, list(idx)] = 1.0 / len(idx)
        bones = a[[i for i, _ in skeleton.bones]] - a[[j for _, j in skeleton.bones]]  # (K, J)
        self.bones = torch.from_numpy(bones)
        self.needs = torch.from_numpy((bones != 0).astype(np.float32))  # (K, J)
        self.mean = torch.from_numpy(norm.pose_mean[: J * D].copy())
        self.std = torch.from_numpy(norm.pose_std[: J * D].copy())
        self.J, self.D = J, D

    def lengths(self, x: torch.Tensor) -> torch.Tensor:
        B, T, _ = x.shape
        j = (x[..., : self.J * self.D] * self.std + self.mean).reshape(B, T, self.J, self.D)
        return torch.einsum("kj,btjd->btkd", self.bones, j).norm(dim=-1)  # (B, T, K)

    def __call__(self, out: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        B, T, _ = out.shape
        lt = self.lengths(target)
        jm = mask[..., : self.J * self.D].reshape(B, T, self.J, self.D).all(-1)  # (B, T, J)
        missing = (~jm).to(out.dtype) @ self.needs.T  # (B, T, K)
        ref = lt.detach().clamp(min=0.01)
        return masked_mse(self.lengths(out) / ref, lt / ref, missing == 0)


class _JointSpeedSeries:
    """The mean joint speed per frame step of normalised pose channels, for the terms that judge
    how the pace changes over a chunk (``RhythmLoss``, ``EnvelopeLoss``)."""

    def __init__(self, skeleton: Skeleton, norm: Normalisation) -> None:
        self.J, self.D = skeleton.n_joints, skeleton.dim
        self.std = torch.from_numpy(norm.pose_std[: self.J * self.D].copy())

    def speed(self, x: torch.Tensor) -> torch.Tensor:
        """Mean joint speed per frame step (B, T-1), in skeleton units per frame."""
        B, T, _ = x.shape
        j = (x[..., : self.J * self.D] * self.std).reshape(B, T, self.J, self.D)
        return joint_speeds(j, eps=1e-8).mean(-1)


class RhythmLoss(_JointSpeedSeries):
    """How the dance's pace repeats: the squared error of the autocorrelation of the mean joint
    speed over each chunk, at lags ``2, 4, ..., max_lag`` frames, generated against true.

    The motion genre classifier (``livedance.eval.genre``) reads the metre from exactly this
    curve (a waltz's steps repeat every three beats, the other dances' every two or four); the
    per-channel speed term cannot see it. Works on normalised pose channels (B, T, P); a chunk
    counts only where every joint is known in every frame. Differentiable end to end.
    """

    def __init__(self, skeleton: Skeleton, norm: Normalisation, max_lag: int = 48) -> None:
        super().__init__(skeleton, norm)
        self.max_lag = int(max_lag)

    def autocorrelation(self, s: torch.Tensor) -> torch.Tensor:
        """(B, N) -> (B, lags): at lags 2, 4, ... below N, of the centred series."""
        return autocorrelation(s, range(2, min(self.max_lag, s.shape[1] - 1) + 1, 2), eps=1e-6)

    def __call__(self, out: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if out.shape[1] < 6:
            return out.new_zeros(())
        known = mask[..., : self.J * self.D].all(-1).all(-1).to(out.dtype)  # (B,)
        ac_out = self.autocorrelation(self.speed(out))
        ac_true = self.autocorrelation(self.speed(target)).detach()
        err = ((ac_out - ac_true) ** 2).mean(1)
        return (err * known).sum() / known.sum().clamp(min=1.0)


def accel_error(out: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The speed term one derivative up: the squared relative error of each channel's mean
    absolute frame-to-frame change of velocity over the chunk. A dance that zigzags from frame
    to frame (jerky) pays for it as much as one too smooth to move."""
    known = mask[:, 1:] & mask[:, :-1]
    return speed_error(out[:, 1:] - out[:, :-1], target[:, 1:] - target[:, :-1], known)


class FloorLoss:
    """The supporting foot stays on the floor: the squared excess of the lowest foot point's
    vertical change per frame (root height + the lowest of ``FOOT_JOINTS``' heights, after the
    rig when one is given: E12's network feet pass, its rigged feet jump 5 cm) over
    ``slack`` metres, in units of ``slack``. The training dances move their lowest foot point by
    at most 0.83 cm a frame in 99% of their frames (4 cm at most); a hop of the whole body, or a
    toe stabbed down faster, is what the grounder (``livedance.model.ground``) must show as a
    jump of the body. Works on normalised pose channels (B, T, P) of skeletons with a root;
    frames where a foot or the root is unknown count for nothing."""

    def __init__(
        self,
        skeleton: Skeleton,
        norm: Normalisation,
        slack: float = 0.01,
        rig: Rig | None = None,
    ) -> None:
        J, D = skeleton.n_joints, skeleton.dim
        self.J, self.D = J, D
        self.active = skeleton.has_root and D == 3
        self.slack = float(slack)
        self.rig = rig  # with a rig, the feet where the rig puts them (as the dancer shows them)
        if self.active:
            self.feet = [skeleton.index(n) for n in FOOT_JOINTS]
            # the channels a frame needs to be judged: the root's height and the feet's, or,
            # through the rig (which places the feet from the pelvis outwards), every joint's
            joints = range(J * D) if rig is not None else [j * D + 1 for j in self.feet]
            self.channels = torch.tensor([J * D + 1, *joints])
            self.mean = torch.from_numpy(norm.pose_mean.copy())
            self.std = torch.from_numpy(norm.pose_std.copy())

    def low(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, P) -> (B, T): the lowest foot point's height in metres (the model's frame)."""
        n = self.J * self.D
        y = x * self.std + self.mean
        joints = y[..., :n].reshape(*x.shape[:-1], self.J, self.D)
        if self.rig is not None:
            joints = self.rig.apply_torch(joints)
        return y[..., n + 1] + joints[..., self.feet, 1].min(-1).values

    def __call__(self, out: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if not self.active or out.shape[1] < 2:
            return out.new_zeros(())
        known = mask[..., self.channels].all(-1)
        known = (known[:, 1:] & known[:, :-1]).to(out.dtype)
        excess = torch.relu(self.low(out).diff(dim=1).abs() - self.slack) / self.slack
        return (excess**2 * known).sum() / known.sum().clamp(min=1.0)


BAND_EDGES_HZ = (0.0, 1.0, 2.0, 3.0, 4.5, 6.5, 9.0, 12.5)  # band_error's bands (fps 25)


def band_amplitudes(x: torch.Tensor, fps: float = 25.0) -> torch.Tensor:
    """(B, N, C) series -> (B, bands, C): the amplitude of each channel in the frequency bands
    ``BAND_EDGES_HZ`` over the series, Hann-windowed (a slow sway stays in its own band)."""
    n = x.shape[1]
    freq = torch.fft.rfftfreq(n, d=1.0 / fps)
    window = torch.hann_window(n, periodic=False, dtype=x.dtype)[None, :, None]
    edges = BAND_EDGES_HZ
    member = torch.stack([(freq >= lo) & (freq < hi) for lo, hi in zip(edges, edges[1:])], 1)
    power = torch.fft.rfft(x * window, dim=1).abs() ** 2  # (B, F, C)
    return (torch.einsum("bfc,fn->bnc", power, member.to(x.dtype)) + 1e-8).sqrt()


def _relative_band_error(bo: torch.Tensor, bt: torch.Tensor, known: torch.Tensor) -> torch.Tensor:
    """Squared error of band amplitudes (B, bands, C), generated against true, in units of each
    channel's typical true amplitude over all bands (a band the dance barely uses does not make
    its error huge), summed over the bands and averaged over the known (B, C) channels."""
    bt = bt.detach()
    k = known.unsqueeze(1).to(bo.dtype)  # (B, 1, C)
    total = (bt.sum(1, keepdim=True) * k).sum(0, keepdim=True)  # (1, 1, C)
    scale = total / k.sum(0, keepdim=True).clamp(min=1.0) + 1e-3
    err = ((bo - bt) / scale) ** 2 * k
    return err.sum() / k.sum().clamp(min=1.0)


def band_error(
    out: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, fps: float = 25.0
) -> torch.Tensor:
    """How fast the dance moves at each pace: the squared relative error of each channel's
    velocity amplitude in the frequency bands ``BAND_EDGES_HZ`` over the chunk, generated
    against true, relative to the channel's typical amplitude over all bands. A tremble (E1's
    6.25 Hz, E6's 3 Hz) pays for the energy the real dance lacks in its band and for the slow
    motion it lacks at 0-2 Hz, where the mean speed terms only see the sum of them. Chunks with
    an unknown frame in a channel leave that channel out."""
    if out.shape[1] < 8:
        return out.new_zeros(())
    known = (mask[:, 1:] & mask[:, :-1]).all(1)  # (B, P)
    bo = band_amplitudes(out[:, 1:] - out[:, :-1], fps)
    bt = band_amplitudes(target[:, 1:] - target[:, :-1], fps)
    return _relative_band_error(bo, bt, known)


class EnvelopeLoss(_JointSpeedSeries):
    """How the dance's pace swells and ebbs: the band error (``band_error``'s bands) of the
    fluctuation of the mean joint speed over the chunk (the speed less its chunk mean),
    generated against true. A waltz's speed rises and falls slowly with its bars (the
    evaluation's classifier reads it as a large spread of the speed and a high autocorrelation
    at lags of 5-15 frames); a dance whose speed flickers from frame to frame, or stays level,
    pays for it. Chunks with an unknown joint in any frame count for nothing."""

    def __init__(self, skeleton: Skeleton, norm: Normalisation, fps: float = 25.0) -> None:
        super().__init__(skeleton, norm)
        self.fps = float(fps)

    def __call__(self, out: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if out.shape[1] < 9:
            return out.new_zeros(())
        known = mask[..., : self.J * self.D].all(-1).all(-1, keepdim=True)  # (B, 1)

        def fluctuation(x: torch.Tensor) -> torch.Tensor:  # (B, T, P) -> (B, T-1, 1)
            s = self.speed(x)
            return (s - s.mean(1, keepdim=True)).unsqueeze(-1)

        bo = band_amplitudes(fluctuation(out), self.fps)
        bt = band_amplitudes(fluctuation(target), self.fps)
        return _relative_band_error(bo, bt, known)


def _masked_stats(x: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean/std of x (N, C) over the rows where m (N, C) is True."""
    w = m.astype(np.float64)
    n = np.maximum(w.sum(0), 1.0)
    mean = (x * w).sum(0) / n
    var = (((x - mean) ** 2) * w).sum(0) / n
    return mean.astype(np.float32), np.maximum(np.sqrt(var), STD_FLOOR).astype(np.float32)


def compute_norm(seqs: list, skeleton: Skeleton) -> Normalisation:
    """Train-split statistics of features and pose channels (masked points excluded)."""
    feats = np.concatenate([s.features for s in seqs]).astype(np.float64)
    enc = [encode_poses(s.poses, s.mask, s.root, skeleton) for s in seqs]
    poses = np.concatenate([e[0] for e in enc]).astype(np.float64)
    mask = np.concatenate([e[1] for e in enc])
    fmean, fstd = _masked_stats(feats, np.ones_like(feats, dtype=bool))
    pmean, pstd = _masked_stats(poses, mask)
    return Normalisation(fmean, fstd, pmean, pstd)


def prepare(
    seqs: list,
    norm: Normalisation,
    skeleton: Skeleton,
    context: int = 0,
    means: bool = False,
    window: int = 0,
    stds: bool = False,
) -> list[Prepared]:
    """Normalised tensors of every sequence; with ``context`` the music context (computed from
    the start of each song, as a live stream would; ``sampling.music_context`` with ``means``,
    ``window`` and ``stds``) follows the features."""
    out = []
    channels = context_indices(FeatureConfig().names) if context else None
    for s in seqs:
        p, m = encode_poses(s.poses, s.mask, s.root, skeleton)
        f = norm.features(s.features)
        if channels is not None:
            ctx = music_context(f, channels, context, means, window, stds)
            f = np.concatenate([f, ctx], 1)
        p = np.where(m, (p - norm.pose_mean) / norm.pose_std, 0.0)
        out.append(
            Prepared(
                s.name,
                torch.from_numpy(f.astype(np.float32)),
                torch.from_numpy(p.astype(np.float32)),
                torch.from_numpy(m),
                getattr(s, "genre", "?"),
            )
        )
    return out


def chunk_weights(data: list[Prepared], length: int, genre_balance: float = 0.0) -> np.ndarray:
    """Probability of drawing a chunk from each sequence: by length, with every genre's share
    divided by (its share of the frames) ** ``genre_balance`` (1: every genre equally often)."""
    sizes = np.array([max(len(d.poses) - length + 1, 0) for d in data], np.float64)
    if genre_balance > 0:
        genres = [d.genre for d in data]
        total = {g: sum(sz for sz, h in zip(sizes, genres) if h == g) for g in set(genres)}
        share = {g: v / sizes.sum() for g, v in total.items()}
        sizes = sizes / np.array([max(share[g], 1e-9) ** genre_balance for g in genres])
    return sizes / sizes.sum()


def sample_chunks(
    data: list[Prepared],
    n: int,
    length: int,
    rng: np.random.Generator,
    genre_balance: float = 0.0,
    genre_ids: dict[str, int] | None = None,
) -> Chunks:
    """n random chunks, sequences chosen by ``chunk_weights``."""
    usable = _usable(data, length)
    which = rng.choice(len(usable), size=n, p=chunk_weights(usable, length, genre_balance))
    starts = [(usable[i], int(rng.integers(0, len(usable[i].poses) - length + 1))) for i in which]
    return _chunk_batch(starts, length, genre_ids)


def _usable(data: list[Prepared], length: int) -> list[Prepared]:
    """The sequences long enough for a chunk of ``length`` frames (a DataError if none is)."""
    usable = [d for d in data if len(d.poses) >= length]
    if not usable:
        raise DataError(f"no sequence has the {length} frames a training chunk needs")
    return usable


def _chunk_batch(
    starts: list[tuple[Prepared, int]], length: int, genre_ids: dict[str, int] | None
) -> Chunks:
    """The chunks of ``length`` frames at (sequence, start) ``starts``, with ``genre_ids``
    their genre labels."""
    f = torch.stack([d.features[s : s + length] for d, s in starts])
    p = torch.stack([d.poses[s : s + length] for d, s in starts])
    m = torch.stack([d.mask[s : s + length] for d, s in starts])
    g = None
    if genre_ids is not None:
        g = torch.tensor([genre_ids.get(d.genre, 0) for d, _ in starts], dtype=torch.long)
    return Chunks(f, p, m, g, starts)


class ChunkStreams:
    """Training batches whose rows are streams (``train.carry_chunks``): each row dances
    ``carry`` consecutive chunks of one song, then starts afresh at a new draw (the song by
    ``chunk_weights``, the start uniform), so that the network learns from the states it is in
    tens of seconds into a stream, as it is live, at no extra cost: only the state after each
    chunk is carried on, without its gradient. The rows start out at staggered points of their
    cycles, so that some of them start afresh at every step."""

    def __init__(
        self,
        data: list[Prepared],
        batch: int,
        carry: int,
        genre_balance: float = 0.0,
        genre_ids: dict[str, int] | None = None,
    ) -> None:
        self.data, self.batch, self.carry = data, int(batch), int(carry)
        self.genre_balance, self.genre_ids = genre_balance, genre_ids
        self.rows: list[list | None] = [None] * self.batch  # [sequence, next start, chunks left]

    def _draw(self, length: int, rng: np.random.Generator, first: bool) -> list:
        usable = _usable(self.data, length)
        d = usable[
            int(rng.choice(len(usable), p=chunk_weights(usable, length, self.genre_balance)))
        ]
        start = int(rng.integers(0, len(d.poses) - length + 1))
        left = int(rng.integers(1, self.carry + 1)) if first else self.carry
        return [d, start, left]

    def next(self, length: int, rng: np.random.Generator) -> tuple[Chunks, torch.Tensor]:
        """The next chunk of every row, and the rows that start afresh (B,) bool."""
        starts, fresh = [], []
        for r in range(self.batch):
            row = self.rows[r]
            new = row is None or row[2] == 0 or row[1] + length > len(row[0].poses)
            if new:
                row = self.rows[r] = self._draw(length, rng, first=row is None)
            starts.append((row[0], row[1]))
            fresh.append(new)
            row[1], row[2] = row[1] + length, row[2] - 1
        return _chunk_batch(starts, length, self.genre_ids), torch.tensor(fresh)


def carried_state(model: DanceModel, state: dict | None, fresh: torch.Tensor) -> dict | None:
    """The start state of a batch of streams: the state after the last chunk (detached), with
    the rows in ``fresh`` (B,) bool back at a fresh stream's state."""
    if state is None:
        return None
    init = model.init_state(len(fresh))
    out = {}
    for k, v in state.items():
        keep = fresh.reshape(-1, *[1] * (v.dim() - 1))
        out[k] = torch.where(keep, init[k], v.detach())
    return out


def fixed_chunks(data: list[Prepared], length: int) -> Chunks | None:
    """Every non-overlapping chunk of every sequence, in order (validation)."""
    starts = [(d, s) for d in data for s in range(0, len(d.poses) - length + 1, length)]
    return _chunk_batch(starts, length, None) if starts else None


def sequence_terms(
    cfg: TrainConfig,
    out: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    bone_loss: BoneLoss | None,
    rhythm_loss: RhythmLoss | None,
    floor_loss: FloorLoss | None = None,
    envelope_loss: EnvelopeLoss | None = None,
) -> torch.Tensor:
    """The weighted terms added to the network's own loss, for training and validation alike:
    bone lengths, rhythm, acceleration, speed per band, the lowest foot's steadiness and the
    speed's swell (each only where its weight is above 0)."""
    total = out.new_zeros(())
    if bone_loss is not None and cfg.bone_weight > 0:
        total = total + cfg.bone_weight * bone_loss(out, target, mask)
    if rhythm_loss is not None and cfg.rhythm_weight > 0:
        total = total + cfg.rhythm_weight * rhythm_loss(out, target, mask)
    if cfg.accel_weight > 0:
        total = total + cfg.accel_weight * accel_error(out, target, mask)
    if cfg.band_weight > 0:
        total = total + cfg.band_weight * band_error(out, target, mask)
    if floor_loss is not None and cfg.floor_weight > 0:
        total = total + cfg.floor_weight * floor_loss(out, target, mask)
    if envelope_loss is not None and cfg.envelope_weight > 0:
        total = total + cfg.envelope_weight * envelope_loss(out, target, mask)
    return total


def teacher_pattern(
    length: int, cfg: TrainConfig, auto: bool, phase: int = 0, free: int | None = None
) -> torch.Tensor:
    """(length,) bool: True where the fed-back pose is the ground truth; ``free`` frames of the
    model's own output follow every ``teacher_frames`` of truth (default ``cfg.free_frames``)."""
    free = cfg.free_frames if free is None else free
    if not auto or free == 0:
        return torch.ones(length, dtype=torch.bool)
    period = cfg.teacher_frames + free
    t = (torch.arange(length) + phase) % period
    return t < cfg.teacher_frames


def evaluate(
    model: DanceModel,
    chunks: Chunks | None,
    cfg: TrainConfig,
    auto: bool,
    bone_loss: BoneLoss | None = None,
    rhythm_loss: RhythmLoss | None = None,
    floor_loss: FloorLoss | None = None,
    envelope_loss: EnvelopeLoss | None = None,
) -> float:
    """Mean loss over validation chunks, no noise, the training feedback pattern at phase 0 (the
    rollout schedule's last one, so that every epoch is judged alike)."""
    if chunks is None:
        return float("nan")
    model.eval()
    f, p, m = chunks.features, chunks.poses, chunks.mask
    total, n = 0.0, 0
    with torch.no_grad(), torch.random.fork_rng():
        torch.manual_seed(0)  # a sampling model's draws: the same every epoch
        for s in range(0, len(f), cfg.batch_size):
            sl = slice(s, s + cfg.batch_size)
            teacher = teacher_pattern(f.shape[1], cfg, auto, free=cfg.final_schedule()[1])
            out, loss = model(
                f[sl],
                p[sl],
                mask=m[sl],
                teacher=teacher,
                velocity_weight=cfg.velocity_weight,
                speed_weight=cfg.speed_weight,
                speed_lag=cfg.speed_lag,
                labels=chunk_labels(chunks.starts[sl], f.shape[1], model.config.piece_length),
            )
            loss = loss + sequence_terms(
                cfg, out, p[sl], m[sl], bone_loss, rhythm_loss, floor_loss, envelope_loss
            )
            total += loss.item() * len(f[sl])
            n += len(f[sl])
    model.train()
    return total / max(n, 1)


def grounded(seqs: list) -> list:
    """Copies of Sequences ``seqs`` whose root height is above their own floor (``Grounder``,
    as the run paths ground a dance, but following a lower foot at once: the data's poses are
    kept as they are), for ``train.ground_data``."""
    return [
        s
        if s.root is None
        else dataclasses.replace(
            s,
            root=np.asarray(
                Grounder(s.skeleton, s.fps, drop=None).run(s.poses, s.root)[1], np.float32
            ),
        )
        for s in seqs
    ]


def level_context_columns(config: ModelConfig) -> list[int]:
    """The columns of the music context (``sampling.ContextState``: the autocorrelations, then
    with ``context_means`` every feature's mean) that carry the music's level: the means of the
    features a level moves (``FeatureConfig.level_change``); none without the means."""
    means = config.context_parts["means"]
    if means.start == means.stop:
        return []
    return [means.start + int(k) for k in np.flatnonzero(FeatureConfig().level_change())]


def level_vector(norm: Normalisation, config: ModelConfig) -> torch.Tensor:
    """(F + C,) float32: how a training frame's normalised features and music context rise when
    the music is one decibel louder (``train.augment.level_offsets``; in the context the
    features' means, ``level_context_columns``, while their spreads stay). The autocorrelations
    are left as they are: they take the window's squared mean from its products a lag apart, so
    a level moves them a little (models/README.md, "The music at any level")."""
    per_db = level_offsets(FeatureConfig(), norm.feature_std)
    out = np.zeros(config.n_features + config.context_dim, np.float32)
    out[: len(per_db)] = per_db
    cols = level_context_columns(config)
    if cols:  # the means of the features a level moves, in the same order
        moved = np.flatnonzero(FeatureConfig().level_change())
        out[config.n_features + np.asarray(cols, np.int64)] = per_db[moved]
    return torch.from_numpy(out)


def level_shift(n: int, db: float, levels: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """(n, 1, F + C): the change of ``n`` chunks' inputs heard each at a level drawn uniformly
    within +-``db`` decibels (``levels``: ``level_vector``)."""
    shift = torch.from_numpy(rng.uniform(-db, db, size=n).astype(np.float32))
    return shift[:, None, None] * levels[None, None, :]


def _commonest_genre(data: Sequence) -> str:
    """The genre of the most frames among songs ``data`` (``Prepared`` or ``Sequence``)."""
    frames: dict[str, int] = {}
    for d in data:
        frames[d.genre] = frames.get(d.genre, 0) + len(d.features)
    return max(sorted(frames), key=lambda g: frames[g])


def contexts_and_copies(
    f: np.ndarray,
    genre: str,
    rates: Sequence[float],
    norm: Normalisation,
    config: ModelConfig,
    *,
    plain: bool = True,
) -> list[tuple[np.ndarray, str]]:
    """The music context (T, C) of normalised features ``f`` (T, F) (unless not ``plain``) and
    of their copies played ``rates`` times as fast (``augment.stretch_features``), each with
    ``genre``."""
    names = FeatureConfig().names
    channels = context_indices(names)
    streams = [f] if plain else []
    streams += [stretch_features(f, r, names, norm.feature_mean, norm.feature_std) for r in rates]
    return [(music_context(x, channels, *config.context_form), genre) for x in streams]


def stretched_contexts(
    data: list[Prepared],
    rates: Sequence[float],
    norm: Normalisation,
    config: ModelConfig,
    *,
    every_genre: bool = False,
) -> list[tuple[np.ndarray, str]]:
    """The music context (T, C) and genre of every tempo-stretched copy (``rates``) of the songs
    of ``data`` whose genre is not the commonest (the most frames; ``train.augment``), or of
    every song with ``every_genre``, for the music genre estimator's fit
    (``TrainConfig.genre_stretch``, ``genre_stretch_all``)."""
    if not rates:
        return []
    commonest = None if every_genre else _commonest_genre(data)
    F = config.n_features
    return [
        c
        for d in data
        if d.genre != commonest
        for c in contexts_and_copies(
            d.features[:, :F].numpy(), d.genre, rates, norm, config, plain=False
        )
    ]


def fresh_contexts(
    seqs: list,
    every_s: float,
    rates: Sequence[float],
    norm: Normalisation,
    config: ModelConfig,
    commonest: str | None = None,
    *,
    every_genre: bool = False,
) -> list[tuple[np.ndarray, str]]:
    """The music context (T, C) and genre of streams started fresh every ``every_s`` seconds
    into each song of Sequences ``seqs`` (``augment.fresh_starts``: a live session's first
    seconds, its extractor started there too), and, for the songs of every genre but the
    commonest (of ``seqs``' frames unless given; with ``every_genre``, of every song), of their
    copies played ``rates`` times as fast, for the music genre estimator's fit
    (``TrainConfig.genre_fresh_starts``)."""
    if not every_s:
        return []
    commonest = None if every_genre else commonest or _commonest_genre(seqs)
    out = []
    for s in seqs:
        copies = rates if s.genre != commonest else ()
        for raw in fresh_starts(s.audio_path, s.audio_start, s.duration, every_s, FeatureConfig()):
            f = norm.features(raw)
            out += contexts_and_copies(f, s.genre, copies, norm, config)
    return out


def estimator_pool(
    tr: list[Prepared],
    train: list,
    cfg: TrainConfig,
    norm: Normalisation,
    config: ModelConfig,
    *,
    every_genre: bool | None = None,
) -> list[tuple[np.ndarray, str]]:
    """The music contexts (T, C) and genres the music genre estimator is fit on: each prepared
    training song's of ``tr`` (in order), then the tempo-stretched copies (``genre_stretch``) and
    the streams started fresh in the Sequences ``train`` (``genre_fresh_starts``), every genre's
    copies with ``every_genre`` (unless given: ``genre_stretch_all``)."""
    every = cfg.genre_stretch_all if every_genre is None else every_genre
    F, C = config.n_features, config.context_dim
    out = [(d.features[:, F : F + C].numpy(), d.genre) for d in tr]
    out += stretched_contexts(tr, cfg.genre_stretch, norm, config, every_genre=every)
    out += fresh_contexts(
        train, cfg.genre_fresh_starts, cfg.genre_stretch, norm, config, every_genre=every
    )
    return out


def fit_estimator(
    pool: list[tuple[np.ndarray, str]],
    genre_of: list[int],
    names: list[str],
    cfg: TrainConfig,
    config: ModelConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The music genre estimator (w, b, mean, std) fit on ``pool`` (``estimator_pool``'s, or
    more) with ``cfg``'s settings: the lean of the training songs' genres ``genre_of`` (indices
    into the sorted ``names``), the frames it is fit from and the level it does not read."""
    return fit_genre_estimator(
        [c for c, _ in pool],
        [names.index(g) for _, g in pool],
        len(names),
        prior=genre_prior_bias(genre_of, len(names), cfg.genre_prior),  # 0: adds -0.0, exactly
        skip=cfg.genre_fit_from,
        exclude=level_context_columns(config) if cfg.genre_level_free else (),
    )


def _check_piece_training(cfg: TrainConfig, model_config: ModelConfig) -> None:
    """A piece head learns by cross-entropy alone: the pose terms have no gradient through the
    pieces it dances, so they must be off; its chunks must be longer than a piece."""
    on = [k for k in POSE_TERM_WEIGHTS if getattr(cfg, k) > 0]
    if on:
        raise ConfigError(
            f"train.{on[0]} must be 0 for a model with pieces (it learns by cross-entropy only)"
        )
    if min(cfg.chunk, cfg.final_schedule()[0]) <= model_config.piece_length:
        raise ConfigError(
            f"train.chunk ({cfg.chunk}) must be longer than model.piece_length "
            f"({model_config.piece_length})"
        )


WALTZ = "W"  # the data's waltzes' genre: the one whose dances have a clear bar


def phase_tables(
    tr: list[Prepared], index: np.ndarray, skeleton: Skeleton, norm: Normalisation, fps: float,
    L: int,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The phase prior's tables (``ModelConfig.piece_phase``) of a codebook fitted on the
    prepared training dances ``tr`` (``index``: ``fit_pieces``'s, each row's window; ``L`` its
    piece length): where in its dance's bar each row starts and ends (``pieces.piece_phases``)
    and, per genre in sorted order, 1 for the waltz, whose dances have a clear bar. Training
    builds them, and models/phase_table.py for a checkpoint trained without them."""
    poses, masks = [d.poses.numpy() for d in tr], [d.mask.numpy() for d in tr]
    pw = pace_weights(pose_channel_names(skeleton), norm.pose_mean, norm.pose_std)
    table = piece_phases(index, poses, masks, [d.genre == WALTZ for d in tr], pw, fps, L)
    bars = np.array([g == WALTZ for g in sorted({d.genre for d in tr})], np.float32)
    return table, bars


def train_model(
    train: list,
    val: list,
    model_config: ModelConfig,
    cfg: TrainConfig,
    skeleton: Skeleton,
    *,
    progress: bool = True,
) -> TrainResult:
    """Train on Sequences ``train``, early-stop on ``val``; returns the best model."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    if cfg.ground_data:
        train, val = grounded(train), grounded(val)
    norm = compute_norm(train, skeleton)
    tr = prepare(train, norm, skeleton, *model_config.context_form)
    va = prepare(val, norm, skeleton, *model_config.context_form)
    genre_ids = None
    names = sorted({d.genre for d in tr})
    genre_of = [names.index(d.genre) for d in tr]  # each training dance's genre, by index
    for key in ("genres", "genre_input"):
        n = getattr(model_config, key)
        if n and n != len(names):
            raise ConfigError(
                f"model.{key} is {n} but the training split has "
                f"{len(names)} genres ({', '.join(names)})"
            )
    if model_config.genres or cfg.style_weight > 0:
        genre_ids = {g: i for i, g in enumerate(names)}
    critic = None
    if cfg.style_weight > 0:
        critic = StyleCritic(skeleton, norm.pose_std, cfg.chunk, len(names))
        fitted = critic.fit([d.poses for d in tr], [d.mask for d in tr], genre_of)
        if progress:
            print(f"style critic: {fitted:.3f} of the training songs' windows named right")
    val_len = min(cfg.final_schedule()[0] * 4, max((len(d.poses) for d in va), default=0))
    unset = TrainConfig()  # the estimator's settings left at their defaults need no estimator
    estimator = ("genre_stretch", "genre_stretch_all", "genre_prior", "genre_level_free",
                 "genre_fit_from", "genre_fresh_starts")  # fmt: skip
    for key in estimator:
        if getattr(cfg, key) != getattr(unset, key) and not model_config.genre_input:
            raise ConfigError(f"train.{key} needs model.genre_input (a music genre estimator)")
    if cfg.genre_level_free and not model_config.context_means:
        raise ConfigError("train.genre_level_free needs model.context_means (the level's means)")
    if model_config.piece_song:  # the song prior knows every training song
        model_config = dataclasses.replace(model_config, piece_songs=len(tr))
    model = DanceModel(model_config)
    if model_config.genre_input:  # the fixed music genre estimator, from the train songs only
        pool = estimator_pool(tr, train, cfg, norm, model_config)
        contexts = [c for c, _ in pool[: len(tr)]]  # each training song's own
        est = fit_estimator(pool, genre_of, names, cfg, model_config)
        with torch.no_grad():
            for buf, value in zip(("genre_w", "genre_b", "genre_mean", "genre_std"), est):
                getattr(model, buf).copy_(torch.from_numpy(value))
            if model_config.piece_song:  # how each training song sounds (the song prior)
                songs = song_contexts(contexts, *est[2:])
                model.song_context.copy_(torch.from_numpy(songs))
    if model_config.pieces:  # the codebook of motion pieces, from the train songs only
        _check_piece_training(cfg, model_config)
        poses, masks = [d.poses.numpy() for d in tr], [d.mask.numpy() for d in tr]
        book, index = fit_pieces(
            poses,
            masks,
            model_config.pieces,
            model_config.piece_length,
            seed=cfg.seed,
            members=model_config.piece_members,
            return_index=True,
        )
        with torch.no_grad():
            model.piece_book.copy_(torch.from_numpy(book))
            if model_config.piece_fade:
                join = join_mask(pose_channel_names(skeleton))
                model.piece_join.copy_(torch.from_numpy(join))
            Q = model_config.pieces
            if model_config.piece_genre or model_config.piece_song or model_config.piece_next:
                labels = window_pieces(book, model_config.piece_members, poses, masks)
            if model_config.piece_genre:  # how typical each piece is of each genre (the prior)
                table = piece_genres(labels, genre_of, len(names), Q)
                model.piece_genre.copy_(torch.from_numpy(table))
                if model_config.piece_genre_hold:  # ... and how far each genre's dances lean
                    leans = genre_leans(labels, genre_of, table, len(names))
                    model.genre_lean_ref.copy_(torch.from_numpy(leans))
            if model_config.piece_song:  # ... and of each training song (the song prior)
                table = piece_genres(labels, [*range(len(tr))], len(tr), Q)
                model.piece_song.copy_(torch.from_numpy(table))
            if model_config.piece_next:  # how often each piece follows each (the transitions)
                L = model_config.piece_length
                model.piece_next.copy_(torch.from_numpy(piece_transitions(labels, masks, L, Q)))
            if model_config.piece_pace:  # each piece's pace and the dances' (the pace prior)
                pw = pace_weights(pose_channel_names(skeleton), norm.pose_mean, norm.pose_std)
                speeds = piece_speeds(book, model_config.piece_members, pw)
                model.piece_speed.copy_(torch.from_numpy(speeds))
                model.pace_weights.copy_(torch.from_numpy(pw))
                model.pace_ref.fill_(pace_reference(poses, masks, pw))
            if model_config.piece_pace_genre:  # ... and each genre's dances' pace
                refs = genre_pace_references(poses, masks, genre_of, len(names), pw)
                model.pace_genre_ref.copy_(torch.from_numpy(refs))
            if model_config.piece_phase:  # where in its dance's bar each row starts and ends
                table, bars = phase_tables(
                    tr, index, skeleton, norm, train[0].fps, L=model_config.piece_length
                )
                model.piece_phase.copy_(torch.from_numpy(table))
                model.phase_genres.copy_(torch.from_numpy(bars))  # ... which genres have a bar
            if model_config.tempo_follow:  # the tempo clock's tables: each genre's songs' repeats
                clock, followed, _ = tempo_tables(
                    [s.features for s in train], [s.genre for s in train], FeatureConfig().names
                )
                model.tempo_template.copy_(torch.from_numpy(clock))
                model.tempo_genres.copy_(torch.from_numpy(followed))  # ... which read reliably
        tr, va = with_piece_labels(model, tr), with_piece_labels(model, va)
    val_chunks = fixed_chunks(va, val_len) if val_len >= 2 else None
    model.train()
    levels = level_vector(norm, model_config) if cfg.level_db else None
    bone_loss = BoneLoss(skeleton, norm)
    rhythm_loss = RhythmLoss(skeleton, norm, cfg.rhythm_lag)
    rig = rig_for_training(skeleton, train)
    floor_loss = FloorLoss(skeleton, norm, rig=rig)
    envelope_loss = EnvelopeLoss(skeleton, norm)
    streams = None
    if cfg.carry_chunks:
        streams = ChunkStreams(tr, cfg.batch_size, cfg.carry_chunks, cfg.genre_balance, genre_ids)
    carried: dict | None = None
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    n_frames = sum(len(d.poses) for d in tr)
    per_epoch = cfg.chunks_per_epoch or max(cfg.batch_size, n_frames // cfg.chunk)
    steps = max(1, math.ceil(per_epoch / cfg.batch_size))
    history: dict[str, list[float]] = {"train": [], "val": [], "seconds": []}
    best, best_state, best_epoch, bad = math.inf, None, 0, 0
    start = time.perf_counter()
    stopped = "epochs"
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.epochs * steps, unit="batch", dynamic_ncols=True, leave=True)
    epoch = 0
    for epoch in range(1, cfg.epochs + 1):
        auto = epoch > cfg.warmup_epochs
        chunk, free = cfg.schedule(epoch)
        losses = []
        for _ in range(steps):
            if streams is not None:  # the rows go on dancing their songs from the last chunk
                batch, fresh = streams.next(chunk, rng)
                start_state = carried_state(model, carried, fresh)
            else:
                batch = sample_chunks(
                    tr, cfg.batch_size, cfg.burn_in + chunk, rng, cfg.genre_balance, genre_ids
                )
                start_state = None
            f, p, m, g = batch.features, batch.poses, batch.mask, batch.genre
            if streams is None and cfg.level_db:  # each chunk's music at its own level
                f = f + level_shift(len(f), cfg.level_db, levels, rng)
            if cfg.burn_in and auto:  # the chunk starts from the network's own long rollout
                start_state = model.run_free(f[:, : cfg.burn_in], cfg.noise)
            f, p, m = f[:, cfg.burn_in :], p[:, cfg.burn_in :], m[:, cfg.burn_in :]
            after = [(d, s + cfg.burn_in) for d, s in batch.starts]  # where the chunks start now
            final: list | None = [] if streams is not None else None
            phase = int(rng.integers(0, cfg.teacher_frames + free))
            teacher = teacher_pattern(chunk, cfg, auto, phase, free)
            out, loss = model(
                f,
                p,
                mask=m,
                teacher=teacher,
                noise=cfg.noise,
                velocity_weight=cfg.velocity_weight,
                speed_weight=cfg.speed_weight,
                speed_lag=cfg.speed_lag,
                state=start_state,
                genre=g if model_config.genres else None,
                genre_weight=cfg.genre_weight,
                final_state=final,
                labels=chunk_labels(after, chunk, model_config.piece_length),
            )
            carried = final[0] if final else None
            loss = loss + sequence_terms(
                cfg, out, p, m, bone_loss, rhythm_loss, floor_loss, envelope_loss
            )
            if critic is not None:
                loss = loss + cfg.style_weight * critic(out, g, m)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            losses.append(loss.item())
            if bar is not None:
                bar.update(1)
                bar.set_description(f"epoch {epoch}/{cfg.epochs} loss {np.mean(losses):.4f}")
        vloss = evaluate(
            model, val_chunks, cfg, True, bone_loss, rhythm_loss, floor_loss, envelope_loss
        )
        history["train"].append(float(np.mean(losses)))
        history["val"].append(vloss)
        history["seconds"].append(time.perf_counter() - start)
        if bar is not None:
            bar.set_postfix(val=f"{vloss:.4f}")
        # Early stopping only compares epochs trained the same way (after the warm-up); while
        # the rollout schedule grows, the best epoch is kept but patience does not run out.
        score = vloss if not math.isnan(vloss) else history["train"][-1]
        grown = epoch > cfg.warmup_epochs + cfg.grow_epochs
        if auto or cfg.warmup_epochs >= cfg.epochs:
            if score < best:
                best, best_epoch, bad = score, epoch, 0
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            elif grown:
                bad += 1
                if bad >= cfg.patience:
                    stopped = f"early stopping after {cfg.patience} epochs without improvement"
                    break
        if cfg.max_minutes and time.perf_counter() - start > cfg.max_minutes * 60:
            stopped = f"time limit of {cfg.max_minutes:g} minutes"
            break
    if bar is not None:
        bar.close()
    if best_state is not None:
        model.load_state_dict(best_state)
    else:
        best_epoch = epoch
    model.eval()
    return TrainResult(
        model, norm, history, best_epoch, epoch, time.perf_counter() - start, stopped, rig
    )


def plot_losses(history: dict[str, list[float]], path: Path, title: str) -> None:
    """Loss-curve PNG (train and validation loss per epoch), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ep = np.arange(1, len(history["train"]) + 1)
    ax.plot(ep, history["train"], label="train")
    ax.plot(ep, history["val"], label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (MSEM + weighted velocity, speed, bone terms)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def loss_plot_path(out: Path) -> Path:
    return out.with_name(out.stem + ".loss.png")


def run_training(
    data_dir: str,
    arch: str | None,
    run: RunConfig,
    out: Path,
    *,
    progress: bool = True,
    fps: float = 25.0,
) -> Path:
    """Load data, split, train, save the checkpoint and the loss curve; returns the path."""
    from livedance.data import load_dataset, split_sequences

    cfg = run.train
    check_writable_dir(out)
    torch.set_num_threads(cfg.threads)
    fc = FeatureConfig()
    seqs = load_dataset(data_dir, feature_config=fc, progress=progress, fps=fps)
    split = split_sequences(seqs, seed=cfg.split_seed, val=cfg.val_fraction, test=cfg.test_fraction)
    if not split.train:
        raise DataError(f"{data_dir}: no sequence is left for training after the split")
    skeleton = split.train[0].skeleton
    pose_dim = len(pose_channel_names(skeleton))
    mcfg = run.model_config(fc.dim, pose_dim, arch)
    res = train_model(split.train, split.val, mcfg, cfg, skeleton, progress=progress)
    training = {
        "data": str(data_dir),
        "sequences": {k: v for k, v in split.names().items()},
        "frames": {
            k: int(sum(len(s) for s in getattr(split, k))) for k in ("train", "val", "test")
        },
        "fps": float(split.train[0].fps),
        "train_config": cfg.to_dict(),
        "epochs_run": res.epochs_run,
        "best_epoch": res.best_epoch,
        "stopped": res.stopped,
        "seconds": round(res.seconds, 1),
        "threads": cfg.threads,
        "torch": torch.__version__,
        "cpu_kernels": torch.backends.cpu.get_cpu_capability(),  # livedance.cli.train.KERNELS
        "parameters": count_parameters(res.model),
        "genres": sorted({s.genre for s in split.train}),
    }
    metrics = {
        "train_loss": res.history["train"],
        "val_loss": res.history["val"],
        "best_val_loss": min((v for v in res.history["val"] if not math.isnan(v)), default=None),
    }
    save_checkpoint(
        out,
        res.model,
        skeleton=skeleton,
        feature_config=fc,
        norm=res.norm,
        training=training,
        metrics=metrics,
        rig=res.rig,
    )
    plot_losses(res.history, loss_plot_path(out), f"{mcfg.arch} on {Path(data_dir).name}")
    if progress:  # a time limit gives another model than the epochs would: say which it was
        print(
            f"trained {res.epochs_run} of {cfg.epochs} epochs in {res.seconds / 60:.1f} minutes, "
            f"the best at epoch {res.best_epoch} (stopped: {res.stopped})"
        )
    return out
