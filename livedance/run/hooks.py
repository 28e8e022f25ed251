"""Frame hooks: what the session does to each pose between ``Dancer.step`` and the sinks.

A hook is called once per sent frame as ``hook(k, feat, joints, root) -> (joints, root)``, in
order: the gate (``run.gate.Gate``: rest in silence), grounding (``Grounding``: feet on the
floor), smoothing (``Smoothing``: One-Euro on the positions), then ``AudioOut`` (hands the
frame's music analysis to the OSC senders for ``/livedance/audio``) and ``DancerOut`` (what the
dancer follows, for ``/livedance/dancer``). ``build_hooks`` makes the
list from the session's options. Hooks may have a ``status() -> str`` shown in the status line.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from livedance.data.dwm import GENRE_NAMES
from livedance.model.ground import Grounder
from livedance.run.gate import Gate
from livedance.run.tempo import TempoTracker


class Grounding:
    """The lowest foot on the floor, and no foot through it (``livedance.model.ground``): root
    height above the floor, a leg bent where a foot would go below it."""

    def __init__(self, skeleton, fps: float) -> None:
        self.grounder = Grounder(skeleton, fps)

    def __call__(self, k: int, feat: np.ndarray, joints: np.ndarray, root):
        return self.grounder.step(joints, root)


class Smoothing:
    """One-Euro filter (Casiez et al. 2012) on every joint coordinate and the root.

    Cutoff ``min_cutoff + beta * |speed|`` Hz per coordinate, the speed low-passed at
    ``d_cutoff`` Hz: at rest the positions are smoothed at ``min_cutoff`` (jitter gone), a fast
    limb gets a high cutoff (little lag). Defaults: ``min_cutoff`` 1.5 Hz, ``beta`` 1.0 (a
    limb at 2 m/s: 3.5 Hz, about 45 ms of lag), ``d_cutoff`` 1 Hz.
    """

    def __init__(self, fps: float, min_cutoff: float = 1.5, beta: float = 1.0,
                 d_cutoff: float = 1.0) -> None:  # fmt: skip
        self.dt = 1.0 / float(fps)
        self.min_cutoff, self.beta, self.d_cutoff = float(min_cutoff), float(beta), float(d_cutoff)
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None

    def _alpha(self, cutoff):
        tau = 1.0 / (2.0 * math.pi * cutoff)
        return 1.0 / (1.0 + tau / self.dt)

    def filter(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, np.float64)
        if self._x is None or self._x.shape != x.shape:
            self._x, self._dx = x.copy(), np.zeros_like(x)
            return x
        dx = (x - self._x) / self.dt
        self._dx = self._dx + self._alpha(self.d_cutoff) * (dx - self._dx)
        a = self._alpha(self.min_cutoff + self.beta * np.abs(self._dx))
        self._x = self._x + a * (x - self._x)
        return self._x.copy()

    def __call__(self, k: int, feat: np.ndarray, joints: np.ndarray, root):
        joints = np.asarray(joints, np.float32)
        packed = joints.reshape(-1) if root is None else np.concatenate([joints.reshape(-1), root])
        out = self.filter(packed).astype(np.float32)
        n = joints.size
        return out[:n].reshape(joints.shape), (None if root is None else out[n:])


class AudioOut:
    """The frame's music analysis for ``/livedance/audio`` and a stable tempo for the beat.

    Each frame it sets ``audio`` on every sink that has that attribute (``OscSender``): level
    (dBFS), onset strength, beat phase (0..1, 0 on the beat), the tracked tempo (bpm,
    ``run.tempo``) and aubio's tempo confidence. Only finite numbers.
    """

    def __init__(self, feature_config, fps: float, sinks: Sequence) -> None:
        cfg = feature_config
        names = cfg.names
        self._rms = cfg.index("log_rms")
        self._onset = cfg.index("onset_strength")
        self._sin = next(i for i, n in enumerate(names) if "sin" in n)
        self._cos = next(i for i, n in enumerate(names) if "cos" in n)
        self._bpm = cfg.index("bpm")
        self._conf = cfg.index("tempo_confidence")
        self.tempo = TempoTracker(fps)
        self.sinks = [s for s in sinks if hasattr(s, "audio")]

    def values(self, feat: np.ndarray) -> tuple[float, float, float, float, float]:
        """(level dBFS, onset strength, beat phase 0..1, tempo bpm, confidence) of a frame."""
        conf = float(feat[self._conf])
        bpm = self.tempo.update(float(feat[self._bpm]) * 100.0, conf)
        phase = math.atan2(float(feat[self._sin]), float(feat[self._cos])) / (2.0 * math.pi)
        values = (20.0 * float(feat[self._rms]), float(feat[self._onset]), phase % 1.0, bpm, conf)
        return tuple(v if math.isfinite(v) else 0.0 for v in values)  # type: ignore[return-value]

    def __call__(self, k: int, feat: np.ndarray, joints: np.ndarray, root):
        values = self.values(feat)
        for sink in self.sinks:
            sink.audio = values
        return joints, root


def genre_names(dancer) -> tuple[str, ...]:
    """The names of the genres a dancer hears (``Dancer.genres``: cha-cha, rumba, tango, waltz
    for the dwm codes; another code as it is), in the order of ``DancerOut``'s index; () for a
    dancer without a steady genre reading."""
    return tuple(GENRE_NAMES.get(c, c) for c in getattr(dancer, "genres", ()))


def set_genre(dancer, code: str | None, model) -> None:
    """``dancer.fixed_genre = code`` (``Dancer.fixed_genre``; None: the estimator's reading),
    or ConfigError naming ``--genre`` and ``model`` where the model has no such genre."""
    from livedance.errors import ConfigError

    try:
        dancer.fixed_genre = code
    except ValueError:
        names = ", ".join(genre_names(dancer))
        has = f"its genres are {names}" if names else "it has no music genre reading"
        raise ConfigError(
            f"--genre {GENRE_NAMES.get(code, code)}: {model} cannot dance a genre set by hand "
            f"({has})"
        ) from None


class DancerOut:
    """What the dancer follows, for ``/livedance/dancer``: each frame it sets ``dancer`` on every
    sink that has that attribute (``OscSender``) to the tempo clock's rate (``Dancer.tempo_rate``,
    1 at the training tempo), the genre its steady reading names (``Dancer.genre_heard``: an
    index into ``genre_names``, -1 for none) and that genre's weight in the reading."""

    def __init__(self, dancer, sinks: Sequence) -> None:
        self.dancer = dancer
        self.sinks = [s for s in sinks if hasattr(s, "dancer")]
        self.names = genre_names(dancer)

    def values(self) -> tuple[float, int, float]:
        """(tempo rate, genre index, its weight) now."""
        d = self.dancer
        genre, weight = getattr(d, "genre_heard", (-1, 0.0))
        return float(getattr(d, "tempo_rate", 1.0)), int(genre), float(weight)

    def __call__(self, k: int, feat: np.ndarray, joints: np.ndarray, root):
        if self.sinks:  # nothing to read where no sink sends it
            values = self.values()
            for sink in self.sinks:
                sink.dancer = values
        return joints, root

    def status(self) -> str:
        """The status line's part: the genre heard, with its weight, and the dancer's tempo
        (each with ``set`` after it where it was set by hand: ``Dancer.fixed_genre``,
        ``Dancer.fixed_tempo``)."""
        rate, genre, weight = self.values()
        set_ = getattr(self.dancer, "fixed_genre", None) is not None
        heard = (
            f"hears {self.names[genre]} {weight:.2f}{' set' if set_ else ''}, "
            if genre >= 0
            else ""
        )
        fixed = getattr(self.dancer, "fixed_tempo", None) is not None
        return f"{heard}tempo {rate:.2f}x{' set' if fixed else ''}"


class PoseChain:
    """One frame from features to the pose that leaves the session: ``Dancer.step``, then the
    hooks in order. While a hook with ``model_idle(feat)`` says so (the gate at rest), the model
    does not step and the hooks get its last pose again; where the dancer can (``snapshot`` and
    ``restore``), its model state goes back, at the first such frame, to the state before the
    frame a hook's ``silence_begins(feat)`` named, so that the silence leaves no trace in it.
    ``__call__(k, feat) -> (joints, root, seconds the model step took)``."""

    def __init__(self, dancer, hooks: Sequence) -> None:
        self.dancer = dancer
        self.hooks = list(hooks)
        self._idlers = [h for h in self.hooks if hasattr(h, "model_idle")]
        self._model_out: tuple | None = None
        self._before_silence: tuple | None = None  # the dancer's snapshot, where it has one
        snapshots = hasattr(dancer, "snapshot") and hasattr(dancer, "restore")
        self._silences = [h for h in self._idlers if snapshots and hasattr(h, "silence_begins")]
        self.idle_frames = 0  # frames the model rested
        self.restored = 0  # times the model went back to its state before a silence

    def __call__(self, k: int, feat: np.ndarray):
        step = 0.0
        if self._model_out is not None and any(h.model_idle(feat) for h in self._idlers):
            joints, root = self._model_out
            self.idle_frames += 1
            if self._before_silence is not None:  # at rest: the silence leaves no trace
                self.dancer.restore(self._before_silence)
                self._before_silence = None
                self.restored += 1
        else:
            if any(h.silence_begins(feat) for h in self._silences):
                self._before_silence = self.dancer.snapshot()
            t0 = time.perf_counter()
            joints, root = self.dancer.step(feat)
            step = time.perf_counter() - t0
            self._model_out = (joints, root)
        for hook in self.hooks:
            joints, root = hook(k, feat, joints, root)
        return joints, root, step


def build_hooks(opts, dancer, sinks: Sequence) -> list:
    """The hooks a session runs, from its ``SessionOptions`` (``gate_db``, ``smooth``)."""
    cfg = dancer.feature_config
    sk = dancer.skeleton
    hooks: list = []
    gate_db = getattr(opts, "gate_db", None)
    if gate_db is not None:
        side = None
        if sk.dim == 3 and "hip_r" in sk.aliases:
            side = (sk.index("hip_r"), sk.index("hip_l"))
        hooks.append(Gate(dancer.fps, cfg.index("log_rms"), gate_db, side=side))
    if getattr(opts, "ground", True):
        hooks.append(Grounding(sk, dancer.fps))
    if getattr(opts, "smooth", False):
        hooks.append(Smoothing(dancer.fps))
    hooks.append(AudioOut(cfg, dancer.fps, sinks))
    hooks.append(DancerOut(dancer, sinks))
    return hooks
