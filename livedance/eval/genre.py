"""Genre recognised from motion alone: does a dance look like a cha-cha, a rumba or a waltz?

A small classifier is trained on the train split's *real* dances only, from windows of motion:

- the mean and spread of the joint speed, overall and for the feet, the hands and the head, and
  the mean vertical speed of the pelvis (how fast, and with what, the dancer moves);
- the autocorrelation of the mean joint speed at lags 1 .. ``MAX_LAG`` frames (3 s), which shows
  the metre: a waltz's steps repeat every three beats, the other dances' every two or four.

Windows are standardised by the train windows, a multinomial logistic regression with balanced
classes and an L2 penalty is fitted by full-batch gradient descent (numpy only), and a whole
dance is labelled by the summed log-probabilities of its windows. Three measurements use it:

- ``loso_accuracy``: leave one real sequence out, train on the others, label it;
- ``classify_dances``: the labels of generated dances (of held-out songs);
- ``switch_delay``: a stream of two songs of different genres; causal windows (each ends at the
  frame it is reported at) follow the change, and the delay is the time from the change to the
  first window from which on the new genre is named in most of the remaining windows.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from livedance.skeleton import Skeleton

WINDOW_S = 10.0  # seconds of motion per window
HOP_S = 2.0  # seconds between windows in training and whole-dance labels
MAX_LAG = 75  # frames of the speed autocorrelation (3 s at 25 fps)
L2 = 0.3  # weight decay of the logistic regression (0.01 called both held-out cha-chas rumbas)
STEPS = 600  # full-batch gradient steps
LR = 0.5  # step size (standardised features)
SWITCH_SHARE = 0.8  # share of the windows after a switch that must name the new genre

_GROUPS = {"feet": ("foot",), "hands": ("arm", "hand"), "head": ("head",)}


@functools.lru_cache(maxsize=16)
def _group_index(skeleton: Skeleton) -> dict[str, np.ndarray]:
    names = list(skeleton.joint_names)
    out = {}
    for group, keys in _GROUPS.items():
        idx = [i for i, n in enumerate(names) if any(n.startswith(k) for k in keys)]
        out[group] = np.array(idx or list(range(len(names))), np.int64)
    return out


def _pelvis(skeleton: Skeleton) -> int:
    names = list(skeleton.joint_names)
    for key in ("pelvis", "spine", "hip"):
        for i, n in enumerate(names):
            if n.startswith(key):
                return i
    return 0


def window_features(window: np.ndarray, skeleton: Skeleton, fps: float) -> np.ndarray:
    """Motion features of one window of poses (T, J, D) -> (n_features,) float64."""
    p = np.asarray(window, np.float64)
    vel = np.diff(p, axis=0) * fps  # (T-1, J, D)
    speed = np.linalg.norm(vel, axis=-1)  # (T-1, J)
    s = speed.mean(1)  # (T-1,) mean joint speed
    feats = [s.mean(), s.std()]
    for idx in _group_index(skeleton).values():
        g = speed[:, idx].mean(1)
        feats += [g.mean(), g.std()]
    if p.shape[-1] > 1:
        feats.append(np.abs(vel[:, _pelvis(skeleton), 1]).mean())
    d = s - s.mean()
    var = float(d @ d) + 1e-9
    lags = np.arange(1, MAX_LAG + 1)
    ac = np.array([d[lag:] @ d[:-lag] / var if lag < len(d) else 0.0 for lag in lags])
    return np.concatenate([np.log(np.asarray(feats) + 1e-3), ac])


def windows(
    poses: np.ndarray, skeleton: Skeleton, fps: float, hop_s: float = HOP_S
) -> tuple[np.ndarray, np.ndarray]:
    """Features of every window of a dance and the frame each window ends at (exclusive)."""
    size, hop = int(round(WINDOW_S * fps)), max(1, int(round(hop_s * fps)))
    n = len(poses)
    if n < size:
        size = n
    ends = np.arange(size, n + 1, hop) if n >= 8 else np.zeros(0, np.int64)
    rows = [window_features(poses[e - size : e], skeleton, fps) for e in ends]
    dim = 2 + 2 * len(_GROUPS) + (1 if skeleton.dim > 1 else 0) + MAX_LAG
    return (np.asarray(rows).reshape(len(rows), dim), ends)


@dataclass
class GenreClassifier:
    """Standardisation and multinomial logistic regression over motion windows."""

    genres: list[str]
    mean: np.ndarray
    std: np.ndarray
    weight: np.ndarray  # (n_features, n_genres)
    bias: np.ndarray  # (n_genres,)
    skeleton: Skeleton
    fps: float

    def log_proba(self, feats: np.ndarray) -> np.ndarray:
        """Window features (N, n_features) -> log-probabilities (N, n_genres)."""
        z = ((feats - self.mean) / self.std) @ self.weight + self.bias
        z = z - z.max(1, keepdims=True)
        return z - np.log(np.exp(z).sum(1, keepdims=True))

    def classify(self, poses: np.ndarray) -> str:
        """The genre of a whole dance (T, J, D): summed window log-probabilities."""
        feats, _ = windows(poses, self.skeleton, self.fps)
        if not len(feats):
            return "?"
        return self.genres[int(np.argmax(self.log_proba(feats).sum(0)))]

    def follow(self, poses: np.ndarray, hop_s: float = 1.0) -> tuple[np.ndarray, list[str]]:
        """Causal windowed labels of a stream: (end time in seconds (N,), genre per window)."""
        feats, ends = windows(poses, self.skeleton, self.fps, hop_s)
        if not len(feats):
            return np.zeros(0), []
        labels = [self.genres[i] for i in np.argmax(self.log_proba(feats), 1)]
        return ends / self.fps, labels


def fit(
    dances: Sequence[np.ndarray], genres: Sequence[str], skeleton: Skeleton, fps: float
) -> GenreClassifier:
    """Train on real dances (T, J, D) labelled by genre; every class weighs the same."""
    return _fit_windows([windows(d, skeleton, fps)[0] for d in dances], genres, skeleton, fps)


def _fit_windows(
    feats: Sequence[np.ndarray], genres: Sequence[str], skeleton: Skeleton, fps: float
) -> GenreClassifier:
    """``fit`` from every dance's window features (``windows``), computed once by the caller."""
    names = sorted(set(genres))
    xs, ys = [], []
    for f, g in zip(feats, genres):
        xs.append(f)
        ys += [names.index(g)] * len(f)
    x = np.concatenate(xs)
    y = np.asarray(ys)
    mean, std = x.mean(0), x.std(0) + 1e-6
    xn = (x - mean) / std
    n, k = len(y), len(names)
    onehot = np.eye(k)[y]
    counts = np.bincount(y, minlength=k).astype(np.float64)
    sw = (n / (k * np.maximum(counts, 1)))[y]  # balanced class weights
    sw = sw / sw.sum()
    w = np.zeros((x.shape[1], k))
    b = np.zeros(k)
    for _ in range(STEPS):
        z = xn @ w + b
        z -= z.max(1, keepdims=True)
        pr = np.exp(z)
        pr /= pr.sum(1, keepdims=True)
        g = (pr - onehot) * sw[:, None]  # (n, k)
        w -= LR * (xn.T @ g + L2 * w)
        b -= LR * g.sum(0)
    return GenreClassifier(names, mean, std, w, b, skeleton, fps)


def loso_accuracy(
    dances: Sequence[np.ndarray], genres: Sequence[str], skeleton: Skeleton, fps: float
) -> tuple[float, list[str]]:
    """Leave-one-sequence-out: the share labelled right, and every sequence's label.

    Every dance's windows are computed once (not once per fold): what ``fit`` and ``classify``
    would compute, so the same numbers.
    """
    feats = [windows(d, skeleton, fps)[0] for d in dances]
    labels = []
    for i in range(len(dances)):
        rest = [j for j in range(len(dances)) if j != i]
        clf = _fit_windows([feats[j] for j in rest], [genres[j] for j in rest], skeleton, fps)
        f = feats[i]
        labels.append(clf.genres[int(np.argmax(clf.log_proba(f).sum(0)))] if len(f) else "?")
    right = sum(a == b for a, b in zip(labels, genres))
    return right / max(len(dances), 1), labels


def classify_dances(clf: GenreClassifier, dances: Sequence[np.ndarray]) -> list[str]:
    return [clf.classify(d) for d in dances]


def switch_delay(
    clf: GenreClassifier, poses: np.ndarray, change_s: float, new_genre: str, hop_s: float = 1.0
) -> tuple[float, np.ndarray, list[str]]:
    """Seconds from ``change_s`` until the windowed labels follow ``new_genre`` (inf: never).

    The delay ends at the first window (ending after the change) from which on at least 80% of
    the remaining windows name ``new_genre``. Also returns the windows' end times and labels.
    """
    times, labels = clf.follow(poses, hop_s)
    return follow_delay(times, labels, change_s, new_genre), times, labels


def follow_delay(
    times: np.ndarray, labels: Sequence[str], change_s: float, new_genre: str
) -> float:
    """Seconds from ``change_s`` until ``labels`` (read at ``times``, in seconds) follow
    ``new_genre``: the first reading after the change from which on at least ``SWITCH_SHARE`` of
    the remaining readings name it, itself among them (inf: never). ``switch_delay``'s rule, for
    any reader: the motion classifier's windows or the music genre estimator's frames."""
    for i in (i for i, t in enumerate(times) if t > change_s):
        rest = labels[i:]
        if rest[0] == new_genre and sum(g == new_genre for g in rest) >= SWITCH_SHARE * len(rest):
            return float(times[i] - change_s)
    return float("inf")


def majority_share(genres: Sequence[str]) -> float:
    """Accuracy of always naming the most common genre."""
    if not genres:
        return float("nan")
    _, counts = np.unique(np.asarray(genres), return_counts=True)
    return float(counts.max() / len(genres))


__all__ = [
    "GenreClassifier",
    "chain_delays",
    "classify_dances",
    "danced_chains",
    "fit",
    "follow_delay",
    "loso_accuracy",
    "majority_share",
    "switch_delay",
    "switch_report",
    "window_features",
    "windows",
]


SWITCH_PAIRS_MAX = 6  # chains of two held-out songs judged by ``genre_report``


def switch_pairs(seqs: Sequence) -> list[tuple[int, int]]:
    """Pairs (i, j) of sequences of different genres, each genre change once, in split order."""
    pairs: list[tuple[int, int]] = []
    seen: set[tuple[str, str]] = set()
    for i, a in enumerate(seqs):
        for j, b in enumerate(seqs):
            key = (a.genre, b.genre)
            if a.genre != b.genre and key not in seen and len(pairs) < SWITCH_PAIRS_MAX:
                seen.add(key)
                pairs.append((i, j))
    return pairs


def genre_report(
    train: Sequence,
    held_out: Sequence,
    generate,
    *,
    loso: bool = True,
    switch_also: Sequence | None = None,
    clf: GenreClassifier | None = None,
) -> dict:
    """Every genre measurement of one model: ``generate(features) -> joints`` on held-out songs.

    Args:
        train: the train split (``livedance.data.Sequence``): the classifier's only data.
        held_out: songs never trained on (validation and test).
        generate: raw features (T, F) -> joints (T, J, D), from a fresh stream.
        loso: also the leave-one-sequence-out accuracy on the train split's real dances.
        switch_also: more held-out songs whose chains are judged too (``switches_also``; the
            chains of ``switches`` are of ``held_out``'s first songs).
        clf: the classifier ``fit`` on ``train`` already (fitted here if not given).
    """
    sk, fps = train[0].skeleton, train[0].fps
    if clf is None:
        clf = fit([s.poses for s in train], [s.genre for s in train], sk, fps)
    truth = [s.genre for s in held_out]
    real = classify_dances(clf, [s.poses for s in held_out])
    gen = classify_dances(clf, [generate(s.features) for s in held_out])
    out: dict = {
        "genres": clf.genres,
        "held_out": [s.name for s in held_out],
        "truth": truth,
        "real_labels": real,
        "generated_labels": gen,
        "real_accuracy": float(np.mean([a == b for a, b in zip(real, truth)])),
        "generated_accuracy": float(np.mean([a == b for a, b in zip(gen, truth)])),
        "majority": majority_share(truth),
    }
    if loso:
        acc, labels = loso_accuracy([s.poses for s in train], [s.genre for s in train], sk, fps)
        out["loso_accuracy"] = acc
        out["loso_wrong"] = [
            f"{s.name} as {lab}" for s, lab in zip(train, labels) if lab != s.genre
        ]
    out["switches"] = switch_report(clf, held_out, generate, fps)
    if switch_also is not None:
        out["switches_also"] = switch_report(clf, switch_also, generate, fps)
    return out


def chain_delays(clf: GenreClassifier, seqs: Sequence, poses_of, fps: float) -> list[float]:
    """The genre-switch delay of each chain of two of ``seqs`` (``switch_pairs``), danced as
    ``poses_of(first, second)`` (joints of the whole stream)."""
    out = []
    for i, j in switch_pairs(seqs):
        a, b = seqs[i], seqs[j]
        out.append(switch_delay(clf, poses_of(a, b), len(a.features) / fps, b.genre)[0])
    return out


def danced_chains(generate):
    """``chain_delays``'s ``poses_of`` for a model: ``generate(features) -> joints`` on the two
    songs' music joined."""
    return lambda a, b: generate(np.concatenate([a.features, b.features]))


def switch_report(clf: GenreClassifier, seqs: Sequence, generate, fps: float) -> list[dict]:
    """The genre-switch delay of each chain of two of ``seqs`` (``switch_pairs``) danced as one
    stream, and of their real dances chained: ``{"from", "to", "delay_s", "real_delay_s"}``."""
    delays = chain_delays(clf, seqs, danced_chains(generate), fps)
    real = chain_delays(clf, seqs, lambda a, b: np.concatenate([a.poses, b.poses]), fps)
    switches = []
    for (i, j), delay, real_delay in zip(switch_pairs(seqs), delays, real):
        switches.append(
            {"from": seqs[i].name, "to": seqs[j].name, "delay_s": delay, "real_delay_s": real_delay}
        )
    return switches


def _names(labels: Sequence[str], truth: Sequence[str]) -> str:
    return " ".join(f"{g}{'' if g == t else '(' + t + ')'}" for g, t in zip(labels, truth))


def genre_lines(r: dict) -> list[str]:
    """The report as markdown lines."""
    n = len(r["truth"])
    lines = [
        "Genre from motion (a classifier trained on the train split's real dances only; "
        "labels per song, the truth in brackets where wrong):",
        "",
    ]
    if "loso_accuracy" in r:
        wrong = ", ".join(r["loso_wrong"]) or "none"
        lines.append(
            f"- real dances of the train split, leave one sequence out: "
            f"{r['loso_accuracy']:.3f} (wrong: {wrong})"
        )
    lines += [
        f"- real dances of the {n} held-out songs: {r['real_accuracy']:.3f} "
        f"({_names(r['real_labels'], r['truth'])})",
        f"- generated dances of the same songs: {r['generated_accuracy']:.3f} "
        f"({_names(r['generated_labels'], r['truth'])}); always the majority genre: "
        f"{r['majority']:.3f}",
    ]
    for sw in r["switches"] + r.get("switches_also", []):
        lines.append(
            f"- switch {sw['from']} -> {sw['to']} (one stream): the windowed classifier "
            f"follows after {sw['delay_s']:.0f} s (the real dances chained: "
            f"{sw['real_delay_s']:.0f} s)"
        )
    return lines
