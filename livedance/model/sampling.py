"""What the sampling LSTM-SA adds to the network's step: seeded draws and the slow music context.

Both are plain numpy here (the reference, used by ``DanceModel.step`` through the ``Dancer``'s
PyTorch path and by training); ``livedance.model.kernel`` computes the same numbers inside the
compiled step.

**Draws** come from a counter-based generator: the ``n``-th uniform of a stream with seed ``s``
is splitmix64 of ``key(s) + n * GOLDEN``, so no hidden generator state exists: a stream's place
is one counter, the same seed gives the same dance bit for bit, and a whole song generated in one
call draws exactly what stepping frame by frame draws. Each frame takes ``2 + 2 P`` uniforms, two per normal
(Box-Muller, cosine branch): one normal picks the mixture component (through the normal CDF),
one per channel scales its spread; ``Draws`` optionally smooths them across frames (AR(1)).

**The music context** (``context`` > 0 in ``ModelConfig``) is a causal summary of the last few
seconds of the song, the metre that separates a waltz from a cha-cha
(``/work/shared/notes/genre-in-music.md``): for log RMS and onset strength, an exponentially
weighted autocorrelation at lags ``2, 4, ..., 2 * context`` frames, divided by the weighted
variance (so in -1..1), with a time constant of ``CONTEXT_TAU`` frames, followed (``context_means``) by the
same exponentially weighted mean of every feature (the song's timbre and tempo of the last seconds).
With a ``window`` (``ModelConfig.context_window``) the same summaries are over the last
``window`` frames, each weighing the same, rather than decaying: the autocorrelations are the
window's lagged means of products less its squared mean, divided by its variance, and
``stds`` adds every feature's spread over the window after its mean (the summaries the shared
note's song classifier uses, over 10-s windows). Running sums, with a ring buffer of the window,
keep either form at ``O(lags + features)`` per frame, so the step stays constant-cost. A model
with ``genre_input`` also runs a fixed linear genre estimator over the context (fitted on the
training songs' music, ``fit_genre_estimator``) and reads its probabilities.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
LOG_SIGMA_MIN, LOG_SIGMA_MAX = -7.0, 2.0  # clamp of the mixture's log standard deviations
CONTEXT_CHANNELS: tuple[str, ...] = ("log_rms", "onset_strength")
CONTEXT_TAU = 100.0  # frames (4 s at 25 fps): time constant of the context's averages
CONTEXT_EPS = 1e-3  # added to the weighted variance before dividing
CONTEXT_WARMUP = 250  # frames (10 s at 25 fps) that warm the averages up, left out of fits


def stream_key(seed: int) -> np.uint64:
    """The generator key of a stream seeded with ``seed`` (any int; negative ones wrap)."""
    with np.errstate(over="ignore"):
        return _mix(np.uint64(int(seed) & 0xFFFFFFFFFFFFFFFF) * GOLDEN + np.uint64(1))


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser, elementwise on uint64."""
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        return z ^ (z >> np.uint64(31))


def uniforms(key: np.uint64, start: int, n: int) -> np.ndarray:
    """Uniforms ``start .. start + n - 1`` of stream ``key``, float64 in (0, 1)."""
    with np.errstate(over="ignore"):
        idx = np.arange(start, start + n, dtype=np.uint64)
        bits = _mix(key + idx * GOLDEN)
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * (1.0 / 9007199254740992.0)


def frame_normals(key: np.uint64, frame: int, P: int) -> np.ndarray:
    """The P + 1 fresh standard normals of frame ``frame`` (float64): the component's, then one
    per channel, each from two uniforms (Box-Muller, cosine branch)."""
    u = uniforms(key, frame * (2 + 2 * P), 2 + 2 * P)
    return np.sqrt(-2.0 * np.log(u[0::2])) * np.cos(2.0 * np.pi * u[1::2])


class Draws:
    """The draws of one stream, frame after frame, smoothed across frames.

    ``smoothing`` rho: each normal is an AR(1) process, ``z_t = rho z_(t-1) + sqrt(1 - rho^2)
    n_t`` (still standard normal at every frame; frame 0 takes ``n_0``), so consecutive frames
    deviate from the mixture's means alike rather than jittering; rho = 0: fresh draws. The
    component's normal goes through the normal CDF to the uniform that picks the component.
    """

    def __init__(self, seed: int, P: int, smoothing: float = 0.0) -> None:
        self.key, self.P, self.rho = stream_key(seed), P, float(smoothing)
        self.frame = 0
        self.z = np.zeros(P + 1)

    def next(self) -> tuple[float, np.ndarray]:
        """(uniform of the component, P normals) of the next frame."""
        n = frame_normals(self.key, self.frame, self.P)
        if self.frame == 0:
            self.z = n
        else:
            self.z = self.rho * self.z + np.sqrt(1.0 - self.rho * self.rho) * n
        self.frame += 1
        u = 0.5 * (1.0 + _erf(self.z[0] / np.sqrt(2.0)))
        return float(u), self.z[1:].copy()


def _erf(x: float) -> float:
    import math

    return math.erf(float(x))


def sample_mixture(
    params: np.ndarray, prev: np.ndarray, K: int, temperature: float, u: float, z: np.ndarray
) -> np.ndarray:
    """One pose from the mixture head's output, float32 like the compiled step.

    ``params`` (K + 2 K P,): logits, then K mean changes from ``prev`` (P,), then K log std.
    Temperature T: logits / T pick the component and the std is scaled by T; T = 0 gives the
    mean of the most likely component (deterministic).
    """
    P = len(prev)
    logits = params[:K].astype(np.float64)
    mu = params[K : K + K * P].reshape(K, P)
    ls = np.clip(params[K + K * P :].reshape(K, P), LOG_SIGMA_MIN, LOG_SIGMA_MAX)
    if temperature <= 0:
        k = int(np.argmax(logits))
        return (prev + mu[k]).astype(np.float32)
    w = np.exp((logits - logits.max()) / temperature)
    cum = np.cumsum(w / w.sum())
    k = min(int(np.searchsorted(cum, u, side="right")), K - 1)
    out = prev + mu[k] + np.float32(temperature) * np.exp(ls[k]) * z.astype(np.float32)
    return out.astype(np.float32)


def context_indices(feature_names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Indices of ``CONTEXT_CHANNELS`` among the features (ValueError naming a missing one)."""
    names = list(feature_names)
    missing = [c for c in CONTEXT_CHANNELS if c not in names]
    if missing:
        raise ValueError(f"the music context needs the features {', '.join(missing)}")
    return np.array([names.index(c) for c in CONTEXT_CHANNELS], np.int64)


def context_lags(context: int) -> np.ndarray:
    """The autocorrelation lags of a context of size ``context``: 2, 4, ..., 2 * context."""
    return 2 * np.arange(1, context + 1, dtype=np.int64)


class ContextState:
    """Where the music context of one stream stands; ``update`` is one frame (the reference).

    ``window`` 0: exponentially weighted over ``CONTEXT_TAU`` frames; ``window`` > 0 (more than
    the longest lag): over the last ``window`` frames alike, with every feature's spread too if
    ``stds`` (and ``n_features``)."""

    def __init__(
        self,
        channels: np.ndarray,
        context: int,
        n_features: int = 0,
        window: int = 0,
        stds: bool = False,
    ) -> None:
        self.channels = np.asarray(channels, np.int64)
        self.fmean = np.zeros(n_features)
        self.fsq = np.zeros(n_features if window and stds else 0)  # the window's sums of squares
        self.lags = context_lags(context)
        self.window = int(window)
        C, L = len(self.channels), int(self.lags[-1]) if context else 0
        if self.window and self.window <= L:
            raise ValueError(f"a context window of {window} frames must exceed the lag {L}")
        self.a = float(np.exp(-1.0 / CONTEXT_TAU))
        self.mean = np.zeros(C)  # window: the sums of the values
        self.var = np.zeros(C)  # ... of their squares
        self.cov = np.zeros((C, len(self.lags)))  # ... of their lagged products
        # centred values (window: the values), newest at index pos
        self.ring = np.zeros((C, (self.window if self.window else L) + 1))
        self.fring = np.zeros((n_features if self.window else 0, self.window + 1))
        self.pos = 0
        self.seen = 0

    @property
    def dim(self) -> int:
        return len(self.channels) * len(self.lags) + len(self.fmean) + len(self.fsq)

    def update(self, x: np.ndarray) -> np.ndarray:
        """One normalised feature frame (F,) -> the context (C * lags [+ F [+ F]],) float32."""
        if self.window:
            return self._update_window(x)
        a, b = self.a, 1.0 - self.a
        v = x[self.channels].astype(np.float64)
        self.mean = a * self.mean + b * v
        d = v - self.mean
        L1 = self.ring.shape[1]
        self.pos = (self.pos + 1) % L1
        self.ring[:, self.pos] = d
        self.seen += 1
        self.var = a * self.var + b * d * d
        past = self.ring[:, (self.pos - self.lags) % L1]  # (C, lags)
        past = np.where(self.lags[None] < self.seen, past, 0.0)
        self.cov = a * self.cov + b * d[:, None] * past
        if len(self.fmean):
            self.fmean = a * self.fmean + b * x.astype(np.float64)
        ac = (self.cov / (self.var[:, None] + CONTEXT_EPS)).reshape(-1)
        return np.concatenate([ac, self.fmean]).astype(np.float32)

    def _update_window(self, x: np.ndarray) -> np.ndarray:
        """``update`` over the last ``window`` frames: the frame's values and products join the
        running sums, and the frame ``window`` back leaves them (as ``kernel._context_window``)."""
        W, L1 = self.window, self.ring.shape[1]
        v = x[self.channels].astype(np.float64)
        self.pos = (self.pos + 1) % L1
        self.ring[:, self.pos] = v
        self.seen += 1
        full = self.seen > W  # the frame W back leaves the window
        old = self.ring[:, (self.pos - W) % L1]
        self.mean = self.mean + v
        self.var = self.var + v * v
        new = v[:, None] * self.ring[:, (self.pos - self.lags) % L1]  # (C, lags)
        self.cov = self.cov + np.where(self.lags[None] < self.seen, new, 0.0)
        if full:
            self.mean = self.mean - old
            self.var = self.var - old * old
            self.cov = self.cov - self.ring[:, (self.pos - W + self.lags) % L1] * old[:, None]
        n = float(min(self.seen, W))
        m = self.mean / n
        var = self.var / n - m * m
        pairs = np.maximum(n - self.lags, 1.0)  # the window's pairs a lag apart (none: 0)
        ac = (self.cov / pairs - (m * m)[:, None]) / (var[:, None] + CONTEXT_EPS)
        ac = np.where(self.lags[None] < n, ac, 0.0).reshape(-1)
        out = [ac]
        if len(self.fmean):
            f = x.astype(np.float64)
            self.fring[:, self.pos] = f
            self.fmean = self.fmean + f
            if len(self.fsq):
                self.fsq = self.fsq + f * f
            if full:
                gone = self.fring[:, (self.pos - W) % L1]
                self.fmean = self.fmean - gone
                if len(self.fsq):
                    self.fsq = self.fsq - gone * gone
            fm = self.fmean / n
            out.append(fm)
            if len(self.fsq):
                out.append(np.sqrt(np.maximum(self.fsq / n - fm * fm, 0.0)))
        return np.concatenate(out).astype(np.float32)


def music_context(
    features: np.ndarray,
    channels: np.ndarray,
    context: int,
    means: bool = True,
    window: int = 0,
    stds: bool = False,
) -> np.ndarray:
    """The context of every frame of a stream from a fresh state: (T, F) -> (T, dim)."""
    st = ContextState(channels, context, features.shape[1] if means else 0, window, stds)
    return np.stack([st.update(f) for f in features]) if len(features) else np.zeros((0, st.dim))


def genre_probabilities(
    ctx: np.ndarray, w: np.ndarray, b: np.ndarray, mean: np.ndarray, std: np.ndarray
) -> np.ndarray:
    """The fixed genre estimator: context (..., C) -> probabilities (..., G), float32."""
    z = ((ctx - mean) / std) @ w + b
    z = z - z.max(-1, keepdims=True)
    e = np.exp(z)
    return (e / e.sum(-1, keepdims=True)).astype(np.float32)


def fit_genre_estimator(
    contexts: list[np.ndarray],
    labels: list[int],
    n_genres: int,
    *,
    skip: int = CONTEXT_WARMUP,
    every: int = 10,
    l2: float = 0.1,
    steps: int = 500,
    prior: np.ndarray | None = None,
    exclude: Sequence[int] = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Multinomial logistic regression, balanced classes, on frames ``skip, skip + every ...`` of
    each song's context (the first seconds warm the averages up): (w, b, mean, std).

    ``prior`` (G,), if given, is added to the fitted bias: log-odds that lean the balanced fit
    back towards how common each genre is (``genre_prior_bias``). The context channels
    ``exclude`` are left out: their weights are 0 (mean 0, std 1), so that the estimator does not
    read them at all."""
    xs = [c[skip::every] if len(c) > skip else c[-1:] for c in contexts]
    x = np.concatenate(xs).astype(np.float64)
    y = np.concatenate([np.full(len(c), g) for c, g in zip(xs, labels)])
    out = np.asarray(exclude, np.int64)
    x[:, out] = 0.0
    mean, std = x.mean(0), x.std(0) + 1e-6
    std[out] = 1.0
    xn = (x - mean) / std
    onehot = np.eye(n_genres)[y]
    counts = np.bincount(y, minlength=n_genres)
    sw = (len(y) / (n_genres * np.maximum(counts, 1)))[y]
    sw = sw / sw.sum()
    w, b = np.zeros((x.shape[1], n_genres)), np.zeros(n_genres)
    for _ in range(steps):
        z = xn @ w + b
        z -= z.max(1, keepdims=True)
        pr = np.exp(z)
        pr /= pr.sum(1, keepdims=True)
        g = (pr - onehot) * sw[:, None]
        w -= 0.5 * (xn.T @ g + l2 * w)
        b -= 0.5 * g.sum(0)
    if prior is not None:
        b = b + np.asarray(prior, np.float64)
    f32 = np.float32
    return w.astype(f32), b.astype(f32), mean.astype(f32), std.astype(f32)


def genre_prior_bias(labels: list[int], n_genres: int, weight: float) -> np.ndarray:
    """``weight`` times the log of each genre's share of the songs ``labels`` (one label per
    song, every genre present): (G,) float64, the ``prior`` of ``fit_genre_estimator``. At weight
    1 the balanced fit's probabilities are multiplied by the songs' genre shares (the data's base
    rate, as an unbalanced fit would have it), at 0 they are left balanced."""
    counts = np.bincount(np.asarray(labels, np.int64), minlength=n_genres).astype(np.float64)
    if (counts == 0).any():
        raise ValueError("every genre needs at least one song for the genre prior")
    return weight * np.log(counts / counts.sum())


def song_contexts(
    contexts: list[np.ndarray], mean: np.ndarray, std: np.ndarray, skip: int = CONTEXT_WARMUP
) -> np.ndarray:
    """How each song sounds, (S, C) float32: the mean of its context (T, C) from frame ``skip``
    on (the last frame of a shorter song), normalised by the genre estimator's ``mean`` and
    ``std``. The song prior of ``ModelConfig.piece_song`` finds the nearest of these."""
    rows = []
    for c in contexts:
        c = np.asarray(c, np.float32)
        c = c[skip:] if len(c) > skip else c[-1:]
        rows.append(((c - mean) / std).mean(0))
    return np.stack(rows).astype(np.float32)


__all__ = [
    "CONTEXT_WARMUP",
    "fit_genre_estimator",
    "genre_prior_bias",
    "song_contexts",
    "genre_probabilities",
    "CONTEXT_CHANNELS",
    "ContextState",
    "context_indices",
    "context_lags",
    "Draws",
    "frame_normals",
    "music_context",
    "sample_mixture",
    "stream_key",
    "uniforms",
]
