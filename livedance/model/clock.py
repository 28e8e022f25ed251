"""The tempo clock: the dance follows the music's tempo (``ModelConfig.tempo_follow``).

The network and its pieces dance at the tempo of the training dances. Every waltz of the data is
at one tempo (a bar every 2 s or so), so a song played faster or slower is danced at the
training tempo unless something reads how much faster it is. The clock reads it from the onset
strength, and steps the model that many times as often:

- **The reading.** Every ``HOP`` frames (5 s), the last ``WINDOW`` frames (20 s) of the onset
  strength give an autocorrelation, resampled on a logarithmic lag axis (``lag_profile``). On
  that axis a faster song is the same curve moved to shorter lags, every metrical level alike
  (beat, bar, phrase), so the rate is the shift that best matches the training songs' own
  curve of the genre heard (``read_rate``: the correlation over the overlap, shifts within
  ``MAX_RATE``). Training stores one curve per genre (``tempo_template``) and which genres read
  reliably (``tempo_genres``: the share of training windows a leave-one-song-out curve reads
  within 5% of their rate, at 0.8, 1 and 1.25 times the speed, at least ``RELIABLE``, and at
  least three training songs: ``train.clock.tempo_tables``; the waltz).
- **What it believes.** A reading counts where the steady genre reading names a genre that
  reads reliably, with at least ``MIN_SHARE`` of the reading (not in doubt, as in the seconds
  after a change of song, when the window holds both songs), and the match scores at least
  ``MIN_SCORE`` (and not at the edge of the shifts searched). When the last ``AGREE`` readings
  all count and lie within ``AGREE_TOL`` of their median, the clock's rate becomes that median,
  or 1 where it is within ``DEAD`` of 1 (the training tempo: the dance is then the model's own,
  bit for bit). Where the genre heard is not followed or is in doubt, the rate goes back to 1;
  otherwise it is held.
- **The model's own pace** (``gain``, ``ModelConfig.tempo_gain``): the model goes through a
  waltz's bar a little slower than its training dancers did (0.968x on the training waltzes), so
  while the steady reading names a genre the clock follows (checked every ``HOP`` frames from a
  stream's start, before the first reading too), the model is stepped ``gain`` times the rate
  read or set. ``tempo`` is that rate, the music's; ``rate`` the one stepped at.
- **A rate set by hand** (``fixed``: ``--tempo-rate``, ``/livedance/control/tempo``): the
  model is stepped at that rate from the next frame, whatever the readings say (they go on, so
  that clearing it goes back at once to what they agree on); any genre, and any model. With
  ``follow`` off (``--no-tempo-follow``) nothing is read, and the rate is 1 unless set by hand.
- **The stepping.** At rate r the model takes r internal steps a frame on average: internal
  step i is at internal time i, and frame t is shown at internal time tau_t = tau_{t-1} + r,
  the pose between the two internal steps about it (linear, exact at integer times). Each
  internal step hears the newest frame of music with its tempo feature (``bpm``) divided by r,
  so the model hears the song at the tempo it learnt; a frame heard twice gives its impulses
  (``onset``, ``beat``) once, and those of a frame not heard pass to the next step heard. The
  root's displacement and turn per frame are r times an internal step's (``ROOT_DELTAS``).

The clock is the same for live steps and offline runs: ``Dancer.step`` and ``Dancer.run`` both
go through ``TempoClock.advance``, which splits a block at the reading frames, so a song run
in blocks of any size gives the poses frame-by-frame steps give, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from livedance.features import IMPULSES, TEMPO

COLUMN = "onset_strength"  # the feature the reading's autocorrelation is of
WINDOW = 500  # frames (20 s) of it in a reading
FIRST = 500  # frames heard before the first reading: a whole window (readings from 10 s in, of
#   what there was, locked DANCE_W_30 played 0.8 times as fast at 1.5 times its rate)
HOP = 125  # frames (5 s) between readings
LAG_MIN, LAG_MAX, BINS = 5, 200, 240  # the log-lag axis: 0.2-8 s, 240 points
MAX_RATE = 1.45  # the fastest rate read (and 1 / it the slowest)
AGREE, AGREE_TOL = 3, 0.05  # readings that must agree, and how closely, before the rate moves
DEAD = 0.07  # a rate within this of 1 is danced at 1: the training waltzes' own bars spread 0.93-1.04x of their median
MIN_SCORE = 0.5  # the least correlation of a reading that counts
MIN_SHARE = 0.5  # the least share of the steady genre reading its genre must have
RELIABLE = 0.75  # the least share of training windows read right for a genre to be followed
MIN_FIXED, MAX_FIXED = 0.5, 2.0  # the rates that may be set by hand (``TempoClock.fixed``)
ROOT_DELTAS = ("root_dx", "root_dz", "root_dyaw")  # channels that are changes per frame

_LOGLAG = np.exp(np.linspace(np.log(LAG_MIN), np.log(LAG_MAX), BINS))
_STEP = float(np.log(LAG_MAX / LAG_MIN) / (BINS - 1))  # log-lag per bin
SHIFTS = int(round(np.log(MAX_RATE) / _STEP))  # bins searched either way
_ONE = np.ones(1)
_ONE.flags.writeable = False


def lag_profile(x: np.ndarray) -> np.ndarray:
    """(BINS,) float64: the autocorrelation of a window ``x`` (n,) on the log-lag axis, centred
    and of unit length (the same for any offset and scale of ``x``)."""
    x = np.asarray(x, np.float64)
    x = x - x.mean()
    n = len(x)
    spec = np.fft.rfft(x, 2 * n)
    a = np.fft.irfft(spec * np.conj(spec), 2 * n)[: LAG_MAX + 2]
    a = a / a[0] if a[0] > 0 else np.zeros_like(a)
    v = np.interp(_LOGLAG, np.arange(len(a)), a)
    v = v - v.mean()
    norm = np.linalg.norm(v)
    return v / norm if norm > 0 else v


def shift_scores(template: np.ndarray, profile: np.ndarray) -> np.ndarray:
    """(2 SHIFTS + 1,) float64: for k = -SHIFTS..SHIFTS, the correlation of ``profile``'s bin
    i + k with ``template``'s bin i, over the bins where the two overlap (k > 0: the profile's
    repeats at longer lags, slower music). Every shift at once: one cross-correlation and the
    overlaps' sums from running sums."""
    t, v = np.asarray(template, np.float64), np.asarray(profile, np.float64)
    k = np.arange(-SHIFTS, SHIFTS + 1)
    ab = np.correlate(v, t, "full")[k + BINS - 1]  # sum over i of t[i] v[i + k]
    t_lo, t_hi = np.maximum(0, -k), BINS - np.maximum(0, k)  # the overlap's bins of each
    v_lo, v_hi = np.maximum(0, k), BINS - np.maximum(0, -k)
    n = (t_hi - t_lo).astype(np.float64)

    def sums(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c1 = np.concatenate([[0.0], np.cumsum(x)])
        c2 = np.concatenate([[0.0], np.cumsum(x * x)])
        return c1[hi] - c1[lo], c2[hi] - c2[lo]

    (sa, saa), (sb, sbb) = sums(t, t_lo, t_hi), sums(v, v_lo, v_hi)
    cov = ab - sa * sb / n
    var = (saa - sa * sa / n) * (sbb - sb * sb / n)
    out = np.zeros(len(k))
    ok = var > 0
    out[ok] = cov[ok] / np.sqrt(var[ok])
    return out


def read_rate(template: np.ndarray, profile: np.ndarray) -> tuple[float, float]:
    """How many times as fast as ``template``'s music the music of ``profile`` is, and the
    correlation there (the best of ``shift_scores``; 0 where the best is at the edge of the
    shifts searched, beyond which a better one may lie)."""
    sc = shift_scores(template, profile)
    k = int(np.argmax(sc))
    edge = k in (0, len(sc) - 1)
    return float(np.exp(-(k - SHIFTS) * _STEP)), 0.0 if edge else float(sc[k])


def fixed_rate(value: float | None) -> float | None:
    """A rate to set by hand, checked: None, or a float from ``MIN_FIXED`` to ``MAX_FIXED``
    (ValueError otherwise, naming it)."""
    if value is None:
        return None
    rate = float(value)
    if not MIN_FIXED <= rate <= MAX_FIXED:  # NaN too
        raise ValueError(f"a tempo rate must be from {MIN_FIXED:g} to {MAX_FIXED:g}, not {value!r}")
    return rate


_warm = False


def _warm_up() -> None:
    """One reading of nothing: numpy's first FFT and correlation in a process take milliseconds,
    which a live stream's first reading would otherwise pay."""
    global _warm
    if not _warm:
        read_rate(np.zeros(BINS), lag_profile(np.arange(WINDOW, dtype=np.float64)))
        _warm = True


class TempoClock:
    """One stream's tempo clock (see the module docstring): its onset-strength ring, readings,
    rate, internal time and the last internal poses. ``advance`` runs frames through it."""

    def __init__(
        self,
        templates: np.ndarray,
        genres: np.ndarray,
        names: Sequence[str],
        feature_mean: np.ndarray,
        feature_std: np.ndarray,
        *,
        follow: bool = True,
        fixed: float | None = None,
        gain: float = 1.0,
    ) -> None:
        self.follow = bool(follow)  # the readings set the rate (else 1, or the rate set by hand)
        self.gain = float(gain) if self.follow else 1.0  # the model's own pace, where followed
        self.hearing = False  # the steady reading names a followed genre (the gain applies)
        self.templates = np.asarray(templates, np.float64)  # (G, BINS)
        self.genres = np.asarray(genres, np.float64) > 0  # (G,): followed
        names = list(names)
        self._col = names.index(COLUMN)
        self._tempo = names.index(TEMPO) if TEMPO in names else -1
        self._impulses = [names.index(n) for n in IMPULSES if n in names]
        self._mean = np.asarray(feature_mean, np.float32)
        self._std = np.asarray(feature_std, np.float32)
        self._low = (-self._mean / self._std).astype(np.float32)  # a raw 0, normalised
        self.ring = np.zeros(WINDOW, np.float64)  # the onset strength: frame n at n % WINDOW
        self.seen = 0  # frames pushed
        self.readings: list[float | None] = []  # the last AGREE readings (None: not counted)
        self.heard = 1.0  # the rate the readings agree on (1 where they do not, or not followed)
        self._fixed: float | None = None
        self.tempo = 1.0  # the music's rate now: the one set by hand, else the one heard
        self.rate = 1.0  # the rate the model is stepped at now: tempo, times gain while hearing
        self.fixed = fixed
        self.tau = -1.0  # the internal time of the frame last shown
        self.steps = 0  # internal steps taken
        self.last: np.ndarray | None = None  # the last two internal poses (2, P), newest last
        self.pending: np.ndarray | None = None  # impulses of frames not heard yet (normalised)
        _warm_up()

    @property
    def fixed(self) -> float | None:
        """The rate set by hand (``MIN_FIXED``..``MAX_FIXED``), or None: the readings' rate
        (``heard``) where the clock follows the music, else 1. Settable between any two frames:
        the next frame is stepped at it."""
        return self._fixed

    @fixed.setter
    def fixed(self, value: float | None) -> None:
        self._fixed = fixed_rate(value)
        self._set_rate()

    def _set_rate(self) -> None:
        """The music's rate (the one set by hand, else the one heard where following) and the
        rate stepped at (that, times ``gain`` while a followed genre is heard)."""
        if self._fixed is not None:
            self.tempo = self._fixed
        else:
            self.tempo = self.heard if self.follow else 1.0
        self.rate = self.tempo * self.gain if self.hearing else self.tempo

    def _read(self, genre_avg: np.ndarray) -> None:
        """A reading of the last ``WINDOW`` frames, with the genre the steady reading names;
        sets the rate heard."""
        self._hear(genre_avg)
        self._set_rate()

    def _hear(self, genre_avg: np.ndarray) -> None:
        """``_read``'s reading and agreement: sets ``hearing`` and ``heard`` (the reading from
        ``FIRST`` frames on)."""
        total = float(genre_avg.sum()) if len(genre_avg) else 0.0
        g = int(np.argmax(genre_avg)) if total > 0 else -1
        self.hearing = g >= 0 and bool(self.genres[g]) and genre_avg[g] >= MIN_SHARE * total
        if not self.hearing:
            self.readings, self.heard = [], 1.0  # a genre not followed, or in doubt: own pace
            return
        if self.seen < FIRST:  # the genre heard only: too little music for a reading
            return
        if self.seen < WINDOW:  # the frames heard so far
            ring = self.ring[: self.seen]
        else:
            ring = np.roll(self.ring, -(self.seen % WINDOW))  # oldest first
        rate, score = read_rate(self.templates[g], lag_profile(ring))
        self.readings = (self.readings + [rate if score >= MIN_SCORE else None])[-AGREE:]
        r = self.readings
        if len(r) == AGREE and all(v is not None for v in r):
            m = float(np.median(r))
            if all(abs(v / m - 1.0) < AGREE_TOL for v in r):
                self.heard = m if abs(m - 1.0) > DEAD else 1.0

    def _heard(self, x: np.ndarray, rate: float, first: bool) -> np.ndarray:
        """The normalised frame ``x`` (F,) as an internal step hears it at ``rate``: the tempo
        divided by it, the impulses only at the frame's ``first`` step (with those pending)."""
        if rate == 1.0 and first and self.pending is None:
            return x
        x = x.copy()
        if self._tempo >= 0 and rate != 1.0:
            k, m, s = self._tempo, self._mean[self._tempo], self._std[self._tempo]
            x[k] = ((x[k] * s + m) / np.float32(rate) - m) / s
        for k in self._impulses:
            if not first:
                x[k] = self._low[k]
            elif self.pending is not None:
                x[k] = max(x[k], self.pending[k])
        if first:
            self.pending = None
        return x

    def advance(
        self,
        x: np.ndarray,
        step: Callable[[np.ndarray], np.ndarray],
        genre_avg: Callable[[], np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Normalised frames ``x`` (T, F) -> normalised poses (T, P) and each frame's rate (T,).
        ``step`` runs the model over normalised internal frames (n, F) -> (n, P); ``genre_avg``
        gives the stream's steady genre reading now."""
        T = len(x)
        if T == 1 and not self._reading_due() and self._at_own_pace():  # a live step: shortest
            self.ring[self.seen % WINDOW] = x[0, self._col]
            self.seen += 1
            return self._own_pace(x, step), _ONE
        poses: list[np.ndarray] = []
        rates = np.empty(T, np.float64)
        t = 0
        while t < T:
            if self._reading_due():
                self._read(np.asarray(genre_avg(), np.float64).reshape(-1))
            end = min(T, t + HOP - self.seen % HOP)  # the frames up to the next reading
            seg = x[t:end]
            for i in range(end - t):  # the onset strength (any affine map of it reads alike)
                self.ring[self.seen % WINDOW] = seg[i, self._col]
                self.seen += 1
            poses.append(self._segment(seg, step))
            rates[t:end] = self.rate
            t = end
        if not poses:  # no frames
            return np.zeros((0, 0 if self.last is None else self.last.shape[1]), np.float32), rates
        return np.concatenate(poses), rates

    def _reading_due(self) -> bool:
        """Whether a reading comes before the next frame (never where not following; before
        ``FIRST`` frames, of the genre heard only, where there is a gain)."""
        return self.follow and self.seen % HOP == 0 and (self.seen >= FIRST or self.gain != 1.0)

    def _at_own_pace(self) -> bool:
        """Rate 1, on the whole frames, nothing pending: the next frames are one step each."""
        return self.rate == 1.0 and self.pending is None and self.steps == self.tau + 1

    def _own_pace(self, seg: np.ndarray, step: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """The model's own stepping of frames ``seg`` (n, F): one step a frame, shown as it is."""
        y = step(seg)
        self._keep(y)
        self.tau += len(seg)
        self.steps += len(seg)
        return y

    def _segment(self, seg: np.ndarray, step: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """The poses of frames ``seg`` (n, F) at the clock's rate."""
        r = self.rate
        if r == 1.0 and not float(self.tau).is_integer():
            self.tau = float(np.floor(self.tau))  # back on the whole frames: one shorter step
        if self._at_own_pace():
            return self._own_pace(seg, step)
        heard, shown = [], []
        tau, steps = self.tau, self.steps
        for i in range(len(seg)):
            tau += r
            need = int(np.ceil(tau)) + 1 - steps  # the internal steps this frame
            if need <= 0:  # not heard: its impulses pass on to the next frame heard
                self.pending = seg[i] if self.pending is None else np.maximum(self.pending, seg[i])
            for j in range(need):
                heard.append(self._heard(seg[i], r, j == 0))
            steps += max(need, 0)
            shown.append(tau)
        y = step(np.stack(heard)) if heard else None
        n0 = self.steps  # the internal index of y[0]
        out = np.empty((len(seg), (y if y is not None else self.last).shape[1]), np.float32)
        for i, tau_i in enumerate(shown):
            tau_i = max(tau_i, 0.0)  # a stream's first frames: its first pose until there
            lo = int(np.floor(tau_i))
            f = np.float32(tau_i - lo)
            a = self._pose_at(lo, y, n0)
            out[i] = a if f == 0 else a + f * (self._pose_at(lo + 1, y, n0) - a)
        if y is not None:
            self._keep(y)
        self.tau, self.steps = tau, steps
        return out

    def _pose_at(self, i: int, y: np.ndarray | None, n0: int) -> np.ndarray:
        """Internal pose ``i``: of this segment's ``y`` (from index ``n0``) or the two kept."""
        if y is not None and i >= n0:
            return y[i - n0]
        return self.last[i - (n0 - 2)]

    def _keep(self, y: np.ndarray) -> None:
        """Keep the last two internal poses (the first twice at a stream's start)."""
        if self.last is not None and len(y) == 1:  # a live step: in place
            self.last[0] = self.last[1]
            self.last[1] = y[0]
            return
        older = self.last if self.last is not None else y[:1]
        self.last = np.concatenate([older, y])[-2:].copy()


__all__ = [
    "AGREE",
    "BINS",
    "COLUMN",
    "DEAD",
    "FIRST",
    "HOP",
    "MAX_FIXED",
    "MAX_RATE",
    "MIN_FIXED",
    "MIN_SCORE",
    "MIN_SHARE",
    "RELIABLE",
    "ROOT_DELTAS",
    "TempoClock",
    "WINDOW",
    "fixed_rate",
    "lag_profile",
    "read_rate",
    "shift_scores",
]
