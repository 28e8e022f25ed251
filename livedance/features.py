"""One streaming music-feature extractor for files and the microphone (aubio pvoc + mfcc + tempo).

``FeatureExtractor`` is built once and fed blocks of any size, any rate, any channel count, int
or float. It mixes down, resamples (soxr, streaming) to ``FeatureConfig.samplerate`` and emits one
feature vector per pose frame. Feeding a file whole or in random blocks gives the same numbers;
files and the live microphone go through this same object, so training and live features agree.

Frame ``k`` is the analysis window of ``wsize`` samples that *ends* at canonical sample
``(k + 1) * hop`` (zero-padded before the start), so it is known as soon as the audio of pose
frame ``k`` (audio time ``k / fps`` to ``(k + 1) / fps``) has arrived: live use is causal.

Feature dimensions (``FeatureConfig().names``), 28 by default:

==========  =====================================================================
index       meaning
==========  =====================================================================
0 .. 19     ``mfcc_0`` .. ``mfcc_19``: aubio MFCC (40 mel filters) of the window
20          ``log_rms``: log10 of the window's RMS amplitude (floor 1e-6, so -6 .. 0)
21          ``onset_strength``: log1p of aubio's onset detection function (``specflux``,
            window ``wsize``, hop = the frame hop) for the frame
22          ``onset``: 1.0 if aubio ``onset`` fired on the frame, else 0.0
23          ``beat``: 1.0 if aubio ``tempo`` detected a beat during the frame, else 0.0
24, 25      ``beat_phase_sin``, ``beat_phase_cos``: position within the current beat
            period (0 at a beat), as sin/cos of 2*pi*phase; (0, 1) before the first beat
26          ``bpm``: aubio's tempo estimate / 100 (0 before it has one)
27          ``tempo_confidence``: aubio's tempo confidence
==========  =====================================================================

The beat tracker (aubio ``tempo``) runs on its own finer hop (``tempo_hop``, 11.6 ms) over the
same canonical stream; the extractor processes both hops in sample order, which is what makes
the output independent of how the input was cut into blocks.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
from collections import deque
from dataclasses import asdict, dataclass, fields

import numpy as np

from livedance.audio.decode import iter_large_blocks, mixdown, to_float32
from livedance.errors import AudioError, ConfigError

_LOG_FLOOR = 1e-6
FEATURE_VERSION = 3  # bump when the numbers change: it keys the feature cache
MEL_FLOOR = 1e-5  # floor of the mel energies before log10: silence gives finite, moderate MFCCs
IMPULSES = ("onset", "beat")  # features that mark single frames (a song played faster moves them)
TEMPO = "bpm"  # the feature that is a tempo (a song played r times as fast reads r times it)


def dct_matrix(n_coeffs: int, n_filters: int) -> np.ndarray:
    """Orthonormal DCT-II matrix (n_coeffs, n_filters), the transform aubio's mfcc applies."""
    k = np.arange(n_coeffs)[:, None]
    j = np.arange(n_filters)[None, :]
    d = np.cos(np.pi * k * (j + 0.5) / n_filters) * np.sqrt(2.0 / n_filters)
    d[0] /= np.sqrt(2.0)
    return d


@dataclass(frozen=True)
class FeatureConfig:
    """Feature settings; stored in checkpoints so that live features match training ones."""

    samplerate: int = 22050  # canonical rate every input is resampled to (Hz)
    fps: float = 25.0  # feature frames (= pose frames) per second
    wsize: int = 2048  # FFT window of pvoc / mfcc, as the paper
    n_mfcc: int = 20  # MFCC coefficients kept
    n_filters: int = 40  # mel filters behind the MFCC
    tempo_hop: int = 256  # hop of aubio tempo (samples at samplerate)
    tempo_wsize: int = 1024  # window of aubio tempo
    onset_method: str = "specflux"  # aubio onset detection function

    def __post_init__(self) -> None:
        if not 8000 <= self.samplerate <= 96000:
            raise ConfigError(f"feature samplerate {self.samplerate} is outside 8000..96000 Hz")
        if self.fps <= 0:
            raise ConfigError(f"feature fps {self.fps} must be positive")
        if self.samplerate / self.fps != int(self.samplerate / self.fps):
            raise ConfigError(
                f"samplerate {self.samplerate} / fps {self.fps} is not a whole number of samples"
            )
        if self.wsize & (self.wsize - 1) or self.wsize < 256:
            raise ConfigError(f"wsize {self.wsize} must be a power of two >= 256")

    @property
    def hop(self) -> int:
        """Live hop: samples per pose frame at the canonical rate (samplerate / fps)."""
        return int(self.samplerate / self.fps)

    @functools.cached_property
    def names(self) -> tuple[str, ...]:
        return tuple(f"mfcc_{i}" for i in range(self.n_mfcc)) + (
            "log_rms",
            "onset_strength",
            "onset",
            "beat",
            "beat_phase_sin",
            "beat_phase_cos",
            "bpm",
            "tempo_confidence",
        )

    @functools.cached_property
    def dim(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the dimension called ``name``."""
        return self.names.index(name)

    def level_change(self) -> np.ndarray:
        """(dim,) float64: how much each feature rises when the music is one decibel louder
        (above the floors, below full scale): ``log_rms`` (log10 of an amplitude) by 1/20 and
        ``mfcc_0`` by sqrt(n_filters)/20 (log10 mel energies of the magnitude spectrum, and the
        orthonormal DCT's first row is 1/sqrt(n_filters)); every other MFCC, the beat and the
        tempo not at all (the onset strength barely, not modelled: 0.4 of its 5 at -20 dB). A
        microphone hears a song at the level the room plays it."""
        out = np.zeros(self.dim, np.float64)
        out[self.index("log_rms")] = 1.0 / 20.0
        out[self.index("mfcc_0")] = np.sqrt(self.n_filters) / 20.0
        return out

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> FeatureConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ConfigError(f"unknown feature settings: {', '.join(sorted(unknown))}")
        return cls(**d)


def paper_hop(n_samples: int, n_frames: int, wsize: int = 2048) -> float:
    """The paper's hop for ``n_frames`` pose frames over ``n_samples``: h = w - ((S+1)w - M)/S."""
    if n_frames <= 0:
        raise ValueError(f"n_frames {n_frames} must be positive")
    return wsize - ((n_frames + 1) * wsize - n_samples) / n_frames


class FeatureExtractor:
    """Streaming extractor: ``push`` blocks in, feature frames (k, dim) out.

    Args:
        config: feature settings.
        input_rate: sample rate of the blocks that will be pushed (8 kHz .. 96 kHz).
        hop: samples per frame at the canonical rate; default ``config.hop`` (live). Offline
            extraction for a known frame count passes the paper's hop instead.
    """

    def __init__(
        self,
        config: FeatureConfig | None = None,
        input_rate: int | None = None,
        hop: int | None = None,
    ) -> None:
        import aubio

        self.config = cfg = config or FeatureConfig()
        self.input_rate = int(input_rate or cfg.samplerate)
        if not 8000 <= self.input_rate <= 96000:
            raise AudioError(f"input sample rate {self.input_rate} Hz is outside 8000..96000 Hz")
        self.hop = int(hop or cfg.hop)
        if not 1 <= self.hop <= cfg.wsize:
            raise AudioError(f"hop {self.hop} is outside 1..{cfg.wsize} samples")
        self._resampler = None
        if self.input_rate != cfg.samplerate:
            import soxr

            self._resampler = soxr.ResampleStream(
                self.input_rate, cfg.samplerate, 1, dtype="float32", quality="HQ"
            )
        self._pvoc = aubio.pvoc(cfg.wsize, self.hop)
        # aubio's Slaney mel filterbank, applied as one matrix product per batch of frames:
        # equal to aubio.mfcc (tested) except for the floor that keeps silence finite.
        fb = aubio.filterbank(cfg.n_filters, cfg.wsize)
        fb.set_mel_coeffs_slaney(cfg.samplerate)
        self._mel = np.asarray(fb.get_coeffs(), dtype=np.float64)  # (n_filters, wsize/2 + 1)
        self._dct = dct_matrix(cfg.n_mfcc, cfg.n_filters)  # (n_mfcc, n_filters)
        # onset runs on the frame hop: one detection-function value per pose frame
        self._onset = aubio.onset(cfg.onset_method, cfg.wsize, self.hop, cfg.samplerate)
        self._tempo = aubio.tempo("default", cfg.tempo_wsize, cfg.tempo_hop, cfg.samplerate)
        self._window = np.zeros(cfg.wsize, dtype=np.float32)  # last wsize samples (for RMS)
        self._pending = np.zeros(0, dtype=np.float32)  # canonical samples not yet consumed
        self._pos = 0  # canonical samples consumed by the frame hop
        self._tpos = 0  # canonical samples consumed by the tempo hop
        self._beat_hit = 0.0
        self._last_beat: int | None = None  # canonical sample of the last beat
        self.frames = 0
        self.received = 0  # canonical samples received so far
        # times (s since the stream start) of the latest beats; bounded, so memory stays flat
        self.beats: deque[float] = deque(maxlen=4096)
        self._flushed = False

    @property
    def dim(self) -> int:
        return self.config.dim

    def _canonical(self, block: np.ndarray, last: bool = False) -> np.ndarray:
        mono = mixdown(to_float32(block)) if block.size else np.zeros(0, np.float32)
        if self._resampler is not None:
            mono = self._resampler.resample_chunk(mono, last=last)
        return np.ascontiguousarray(mono, dtype=np.float32)

    def push(self, block: np.ndarray) -> np.ndarray:
        """Feed samples (n,) or (n, channels) of any dtype; return the new frames (k, dim)."""
        if self._flushed:
            raise AudioError("this feature extractor was flushed; build a new one")
        block = np.asarray(block)
        if block.ndim not in (1, 2):
            raise AudioError(f"audio block of shape {block.shape} is neither (n,) nor (n, ch)")
        return self._consume(self._canonical(block))

    def flush(self) -> np.ndarray:
        """End of stream: drain the resampler and zero-pad the last partial frame."""
        if self._flushed:
            return np.zeros((0, self.dim), np.float32)
        out = [self._consume(self._canonical(np.zeros(0, np.float32), last=True))]
        rest = self.received - self._pos  # samples received but not yet in a frame
        if rest > 0:
            out.append(self._consume(np.zeros(self.hop - rest, np.float32), count=False))
        self._flushed = True
        return np.concatenate(out, axis=0)

    def _consume(self, samples: np.ndarray, count: bool = True) -> np.ndarray:
        if samples.size:
            self._pending = np.concatenate([self._pending, samples])
            if count:
                self.received += len(samples)
        cfg = self.config
        # _pending holds canonical samples from absolute index `base` on: both hops (frame and
        # tempo) consume them in sample order, and a sample is kept until both have used it.
        pending = self._pending
        base = min(self._pos, self._tpos)
        end = base + len(pending)
        hop, th, wsize, sr = self.hop, cfg.tempo_hop, cfg.wsize, cfg.samplerate
        kmax = max(0, (end - self._pos) // hop)
        if kmax == 0 and self._tpos + th > end:
            return np.zeros((0, cfg.dim), np.float32)
        # The per-hop work, with everything it touches in locals (this loop is most of the
        # extractor's time that is not aubio's): the same operations in the same order.
        norms = np.empty((kmax, wsize // 2 + 1), np.float64)
        extras = np.empty((kmax, 8), np.float32)
        pvoc, onset, tempo, window = self._pvoc, self._onset, self._tempo, self._window
        get_bpm, get_conf = tempo.get_bpm, tempo.get_confidence
        pos, tpos, k = self._pos, self._tpos, 0
        beat_hit, last_beat = self._beat_hit, self._last_beat
        log10, log1p, sqrt, sin, cos, tau = (math.log10, math.log1p, math.sqrt, math.sin,
                                             math.cos, 2 * math.pi)  # fmt: skip
        while True:
            next_t = tpos + th
            next_f = pos + hop
            if next_t <= next_f and next_t <= end:
                if tempo(pending[tpos - base : next_t - base])[0]:
                    beat_hit = 1.0
                    last_beat = int(tempo.get_last())
                    self.beats.append(last_beat / sr)
                tpos = next_t
            elif next_f <= end:
                chunk = pending[pos - base : next_f - base]
                norms[k] = pvoc(chunk).norm
                fired = float(onset(chunk)[0])
                strength = float(onset.get_descriptor())
                n = len(chunk)
                if n >= wsize:
                    window[:] = chunk[-wsize:]
                else:
                    window[:-n] = window[n:]
                    window[-n:] = chunk
                rms = sqrt(float(np.dot(window, window)) / wsize)
                bpm = float(get_bpm())
                if last_beat is not None and bpm > 0:
                    phase = ((next_f - last_beat) / (60.0 * sr / bpm)) % 1.0
                    ps, pc = sin(tau * phase), cos(tau * phase)
                else:
                    ps, pc = 0.0, 1.0
                extras[k] = (log10(max(rms, _LOG_FLOOR)), log1p(max(strength, 0.0)),
                             1.0 if fired else 0.0, beat_hit, ps, pc, bpm / 100.0,
                             float(get_conf()))  # fmt: skip
                beat_hit = 0.0
                k += 1
                pos = next_f
            else:
                break
        self._pos, self._tpos, self.frames = pos, tpos, self.frames + k
        self._beat_hit, self._last_beat = beat_hit, last_beat
        self._pending = pending[min(pos, tpos) - base :]
        if not k:
            return np.zeros((0, cfg.dim), np.float32)
        energies = norms[:k] @ self._mel.T  # (k, n_filters)
        mfcc = np.log10(np.maximum(energies, MEL_FLOOR)) @ self._dct.T  # (k, n_mfcc)
        out = np.concatenate([mfcc.astype(np.float32), extras[:k]], axis=1)
        if not np.isfinite(out).all():
            out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
        return out


def extract_file(
    path: str | os.PathLike,
    config: FeatureConfig | None = None,
    *,
    n_frames: int | None = None,
    start: float = 0.0,
    duration: float | None = None,
) -> np.ndarray:
    """Features of an audio file through the streaming extractor: (T, dim) float32.

    Args:
        path: any audio file PyAV decodes.
        config: feature settings.
        n_frames: when given, the number of pose frames the audio must be cut into: the hop
            follows the paper's formula ``h = wsize - ((S + 1) * wsize - M) / S`` (rounded to a
            whole sample) and exactly ``n_frames`` frames are returned. Otherwise the live hop
            ``samplerate / fps`` is used and every frame of the audio is returned.
        start, duration: the span of the file to use, in seconds.

    Raises:
        AudioError: unreadable file, or audio shorter than one frame.
    """
    cfg = config or FeatureConfig()
    blocks = iter_large_blocks(path, start=start, duration=duration)
    first, rate = next(blocks)
    source = itertools.chain([first], (b for b, _ in blocks))
    hop = None
    if n_frames is not None:
        # The paper's hop needs M, the length of the span: decode it first, then stream it.
        kept = list(source)
        m_in = sum(len(b) for b in kept)
        hop = int(round(paper_hop(int(round(m_in * cfg.samplerate / rate)), n_frames, cfg.wsize)))
        if hop < 1:
            raise AudioError(
                f"{path}: {m_in / rate:.3f} s of audio is too short for {n_frames} pose frames"
            )
        hop = min(hop, cfg.wsize)
        source = iter(kept)
    ex = FeatureExtractor(cfg, input_rate=rate, hop=hop)
    out = [ex.push(block) for block in source]
    out.append(ex.flush())
    if ex.received < ex.hop:
        raise AudioError(
            f"{path} holds {ex.received / cfg.samplerate * 1000:.1f} ms of audio, "
            f"shorter than one feature frame ({ex.hop / cfg.samplerate * 1000:.0f} ms)"
        )
    feats = np.concatenate(out, axis=0)
    if n_frames is not None:
        if len(feats) < n_frames:
            feats = np.concatenate([feats, np.repeat(feats[-1:], n_frames - len(feats), axis=0)])
        feats = feats[:n_frames]
    return feats
