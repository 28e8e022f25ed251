"""The ``Dancer``: a loaded checkpoint ready to dance, raw features in, poses in skeleton units out."""

from __future__ import annotations

import copy
import os
import sys
from typing import TYPE_CHECKING

import numpy as np

from livedance.features import FeatureConfig
from livedance.model import DEFAULT_MODEL
from livedance.model.checkpoint import Checkpoint, load_checkpoint
from livedance.model.clock import BINS, ROOT_DELTAS, TempoClock, fixed_rate
from livedance.model.config import ModelConfig
from livedance.model.faststep import FAST_ARCHS, FastState, FastStep
from livedance.model.poses import RootState, decode_channels, decode_frame, pose_channel_names
from livedance.model.rig import Rig
from livedance.model.sampling import (
    ContextState,
    Draws,
    context_indices,
    genre_probabilities,
    music_context,
)
from livedance.skeleton import Skeleton

if TYPE_CHECKING:
    from livedance.model.network import DanceModel, State


FIXED_GENRE_BIAS = 30.0  # added to the estimator's logit of a genre set by hand (fixed_genre)


class Dancer:
    """A trained model ready to dance: raw features in, poses in skeleton units out.

    Uses one CPU thread by default (``threads``) and never builds an autograd graph. The
    recurrent architectures step in compiled code (``livedance.faststep``, the same network
    without PyTorch's per-operation overhead; ``fast=False`` keeps ``DanceModel.step``); live
    steps and ``generate`` run the same step, frame after frame. When the
    checkpoint has a rig (``livedance.rig``) every bone of the output is held to the training
    data's length (``rigid``, default on); the network's own feedback is left as it made it.

    The compiled step needs no torch: a ``Dancer`` of a recurrent checkpoint read by
    ``load_dancer`` runs without importing it (``live`` starts faster). The PyTorch model
    (``model``) is built when asked for, or at once without a compiled step; ``threads`` is
    applied to torch then (or at once when torch is already imported).
    """

    def __init__(
        self,
        ckpt: Checkpoint,
        *,
        threads: int | None = 1,
        rigid: bool = True,
        fast: bool = True,
    ) -> None:
        self._threads = threads
        self._model: DanceModel | None = None
        self._fixed_genre: str | None = None  # a genre set by hand (fixed_genre)
        self.checkpoint = ckpt
        self.config: ModelConfig = ckpt.config
        self.skeleton: Skeleton = ckpt.skeleton
        self.feature_config: FeatureConfig = ckpt.feature_config
        n = ckpt.norm
        self._fmean, self._fstd = n.feature_mean, n.feature_std  # float32, (F,)
        self._pmean = n.pose_mean.astype(np.float64)  # channels are decoded in float64
        self._pstd = n.pose_std.astype(np.float64)
        self.rig: Rig | None = ckpt.rig if rigid else None
        self.fast: FastStep | None = (
            FastStep(ckpt.config, ckpt.weights) if fast and ckpt.arch in FAST_ARCHS else None
        )
        if self.fast is None or "torch" in sys.modules:
            _ = self.model  # the PyTorch step is the one used, or torch is loaded anyway
        self.state: State | FastState = {}
        self.root_state = RootState()
        cfg = self.config
        self._ctx_channels = (
            context_indices(self.feature_config.names) if cfg.context else np.zeros(0, np.int64)
        )
        self._context: ContextState | None = None
        self._clock: TempoClock | None = None
        self._follow = True  # the tempo clock on where the model has one (tempo_follow)
        self._fixed_tempo: float | None = None  # a rate set by hand (``fixed_tempo``)
        names = pose_channel_names(self.skeleton)
        self._root_deltas = np.array([names.index(n) for n in ROOT_DELTAS if n in names], np.int64)
        codes = (ckpt.training or {}).get("genres") or ()
        reading = cfg.genre_input and cfg.piece_pace_genre  # a steady genre reading to name
        self._genres = tuple(str(c) for c in codes) if reading else ()
        self._temperature = 1.0
        self._seed = 0
        self.reset()

    @property
    def model(self) -> DanceModel:
        """The PyTorch ``DanceModel`` (eval mode, no gradients), built the first time."""
        if self._model is None:
            import torch

            if self._threads is not None:
                torch.set_num_threads(self._threads)
            model = self.checkpoint.model.eval()
            for p in model.parameters():
                p.requires_grad_(False)
            self._model = model
            self._apply_genre()
        return self._model

    @property
    def fps(self) -> float:
        return self.feature_config.fps

    @property
    def arch(self) -> str:
        return self.config.arch

    @property
    def samples(self) -> bool:
        """Whether the model samples its poses (a mixture head, noise on the fed-back pose, or a
        piece head); if not, seed and temperature change nothing."""
        cfg = self.config
        return cfg.mixtures > 0 or cfg.feedback_noise > 0 or cfg.pieces > 0

    @property
    def tempo_rate(self) -> float:
        """The music's tempo as the tempo clock takes it now (``ModelConfig.tempo_follow``,
        ``livedance.model.clock``): the rate set by hand (``fixed_tempo``), else the music's
        tempo over the training songs' as it reads it, 1.0 at their tempo, where it does not
        follow the genre heard, or without a clock. The model is stepped ``step_rate`` times a
        frame."""
        return self._clock.tempo if self._clock is not None else 1.0

    @property
    def step_rate(self) -> float:
        """How many times a frame the model is stepped now: ``tempo_rate``, times the model's
        ``tempo_gain`` while the steady reading names a genre the clock follows (the waltz)."""
        return self._clock.rate if self._clock is not None else 1.0

    @property
    def genres(self) -> tuple[str, ...]:
        """The codes of the genres the model's steady genre reading weighs (the training split's,
        sorted: ``C``, ``R``, ``T``, ``W`` on the dwm data), in the order of ``genre_heard``'s
        index; empty for a model without that reading (``ModelConfig.piece_pace_genre``)."""
        return self._genres

    @property
    def genre_heard(self) -> tuple[int, float]:
        """The genre the stream's steady reading names now, the one the dance's priors and the
        tempo clock follow: its index in ``genres`` and its weight in the reading (0..1, filling
        from 0 over a stream's first seconds, the likeliest first of equals). (-1, 0.0) where
        the reading has no weight yet, or for a model without one."""
        if not self.genres:
            return -1, 0.0
        avg = np.asarray(self._genre_avg(), np.float64).reshape(-1)
        g = int(np.argmax(avg))
        return (g, float(avg[g])) if avg[g] > 0 else (-1, 0.0)

    @property
    def tempo_follow(self) -> bool:
        """Whether the dance follows the music's tempo where the model has a tempo clock
        (``ModelConfig.tempo_follow``; default True). False dances at the training songs' tempo.
        Takes effect at the next ``reset`` (a new stream)."""
        return self._follow

    @tempo_follow.setter
    def tempo_follow(self, value: bool) -> None:
        self._follow = bool(value)

    @property
    def fixed_tempo(self) -> float | None:
        """A rate set by hand (``clock.MIN_FIXED``..``clock.MAX_FIXED``, 0.5-2): the model is
        stepped that many times a frame (times ``tempo_gain`` while a waltz is heard:
        ``step_rate``) whatever the tempo clock reads (a waltz a DJ plays at 0.8, a fast waltz the
        clock does not follow, another genre, any model), or None: the clock's reading where it
        follows (``tempo_follow``), else 1. Settable between any two frames; kept across
        ``reset``."""
        return self._fixed_tempo

    @fixed_tempo.setter
    def fixed_tempo(self, value: float | None) -> None:
        self._fixed_tempo = fixed_rate(value)  # ValueError for a rate out of range
        self._apply_fixed()

    def _apply_fixed(self) -> None:
        """Hand ``fixed_tempo`` to the stream's clock (one started here where it has none)."""
        if self._clock is None and self._fixed_tempo is not None:
            self._clock = self._new_clock()  # the stream goes on; its clock starts here
        if self._clock is not None:
            self._clock.fixed = self._fixed_tempo

    @property
    def fixed_genre(self) -> str | None:
        """A genre set by hand (one of ``genres``' codes, e.g. ``R``), or None: the music genre
        estimator's reading. Set, the estimator names that genre on every frame (its logit
        raised by ``FIXED_GENRE_BIAS``), so the network, the priors on the draw, the steady
        reading and the tempo clock take the music as that genre (a performer who knows the
        rumba is playing; the estimator hears some songs' openings as another genre). Settable
        between any two frames (the steady reading then moves over its ~10 s); kept across
        ``reset``. ValueError for a code not in ``genres`` (a model without a genre reading has
        none)."""
        return self._fixed_genre

    @fixed_genre.setter
    def fixed_genre(self, value: str | None) -> None:
        if value is not None and value not in self.genres:
            known = ", ".join(self.genres) or "none: this model has no music genre reading"
            raise ValueError(f"genre {value!r} is not one of the model's ({known})")
        self._fixed_genre = value
        self._apply_genre()

    def _genre_bias(self) -> np.ndarray:
        """The music genre estimator's bias (G,) float32 with ``fixed_genre`` applied."""
        b = np.array(self.checkpoint.weights["genre_b"], np.float32)
        if self._fixed_genre is not None:
            b[self.genres.index(self._fixed_genre)] += np.float32(FIXED_GENRE_BIAS)
        return b

    def _apply_genre(self) -> None:
        """Hand ``_genre_bias`` to the steps: the compiled one and, once built, PyTorch's."""
        if not self.config.genre_input:
            return
        b = self._genre_bias()
        if self.fast is not None:
            self.fast.genre_b = b
        if self._model is not None:
            import torch

            if self._model is self.checkpoint._model:  # the checkpoint's, maybe another's too
                if self._fixed_genre is None:
                    return  # its own bias already
                self._model = copy.deepcopy(self._model)  # this dancer's from now on
            self._model.genre_b.copy_(torch.from_numpy(b))

    @property
    def _follows(self) -> bool:
        """Whether this stream's clock reads the music: the model has a tempo clock
        (``ModelConfig.tempo_follow``) and ``tempo_follow`` is on."""
        return bool(self.config.tempo_follow) and self._follow

    def _new_clock(self) -> TempoClock:
        """A tempo clock for this stream: following the music where the model has its tables
        and ``tempo_follow`` is on, else stepping at the rate set by hand (or 1)."""
        w = self.checkpoint.weights
        follow = self._follows
        return TempoClock(
            w["tempo_template"] if follow else np.zeros((1, BINS)),
            w["tempo_genres"] if follow else np.zeros(1),
            self.feature_config.names,
            self._fmean,
            self._fstd,
            follow=follow,
            fixed=self._fixed_tempo,
            gain=self.config.tempo_gain,
        )

    @property
    def temperature(self) -> float:
        """Sampling temperature: 1 samples the learnt distribution, lower is calmer and closer
        to the likeliest pose, 0 deterministic. Settable between any two frames."""
        return self._temperature

    @temperature.setter
    def temperature(self, value: float) -> None:
        t = float(value)
        if not (t >= 0.0 and np.isfinite(t)):
            raise ValueError(f"temperature must be a finite number >= 0, not {value!r}")
        self._temperature = t
        if isinstance(self.state, FastState):
            self.state.temperature[0] = t

    def reset(self, seed: int | None = None) -> None:
        """Start a new stream: fresh model state, root back at the origin.

        ``seed`` chooses the stream of random draws of a sampling model (the same seed gives
        the same dance, bit for bit); None keeps the last one. The temperature is kept.
        """
        if seed is not None:
            self._seed = int(seed)
        self._stream = getattr(self, "_stream", 0) + 1  # which stream a snapshot is of
        if self._model is not None:
            import torch

            torch.manual_seed(self._seed)
        self.state = self.fast.init_state() if self.fast else self.model.init_state(1)
        if isinstance(self.state, FastState):
            self.state.seed(self._seed)
            self.state.temperature[0] = self._temperature
        cfg = self.config
        self._draws = Draws(self._seed, cfg.pose_dim, cfg.draw_smoothing)
        self._context = (
            ContextState(
                self._ctx_channels,
                cfg.context,
                len(self._fmean) if cfg.context_means else 0,
                cfg.context_window,
                cfg.context_stds,
            )
            if cfg.context
            else None
        )
        self._clock = self._new_clock() if self._follows or self._fixed_tempo is not None else None
        self.root_state = RootState()

    def snapshot(self) -> tuple:
        """A copy of the stream's model state (the network's state, its draws, music context and
        tempo clock; not the root's heading and position), for ``restore``."""
        return self._stream, copy.deepcopy((self.state, self._draws, self._context, self._clock))

    def restore(self, snap: tuple) -> None:
        """Go back to a ``snapshot`` of this stream: the frames stepped since leave no trace in
        the model, its draws or its music context. The root goes on from where it is, and the
        temperature and the tempo rate set now (``fixed_tempo``) are kept. After a ``reset`` since the snapshot, nothing changes (the
        new stream is not taken back to the old one's state)."""
        stream, state = snap
        if stream != self._stream:
            return
        self.state, self._draws, self._context, self._clock = copy.deepcopy(state)
        if isinstance(self.state, FastState):
            self.state.temperature[0] = self._temperature
        self._apply_fixed()

    def music_genre(self, features: np.ndarray) -> np.ndarray:
        """What the model's music genre estimator hears in raw features (T, F), frame by frame
        from a fresh stream: (T, genre_input) float32 probabilities, in the order of the
        training split's genres (sorted codes), as the network and the genre prior read them
        (``fixed_genre`` included). ValueError for a model without one (``genre_input`` 0)."""
        cfg = self.config
        if not cfg.genre_input:
            raise ValueError("this model has no music genre estimator (genre_input is 0)")
        x = self._normalise(self._check(features)).astype(np.float32)
        ctx = music_context(x, self._ctx_channels, *cfg.context_form)
        w = self.checkpoint.weights
        return genre_probabilities(ctx, w["genre_w"], self._genre_bias(), w["genre_mean"],
                                   w["genre_std"])  # fmt: skip

    def _normalise(self, f: np.ndarray) -> np.ndarray:
        """Raw features (..., F) -> the model's normalised input, float32."""
        return (f - self._fmean) / self._fstd

    def _channels(self, y: np.ndarray) -> np.ndarray:
        """Normalised model output (..., P) -> channels in skeleton units, float64."""
        return y * self._pstd + self._pmean

    def step(self, feature_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """One raw feature vector (F,) -> joints (J, D) float32 and root (3,) float32 | None."""
        f = np.asarray(feature_frame, dtype=np.float32)
        if f.shape != self._fmean.shape:
            raise ValueError(
                f"feature frame of shape {tuple(f.shape)}, expected {tuple(self._fmean.shape)}"
            )
        x = self._normalise(f)
        if self._clock is not None:
            y, rates = self._clock.advance(x[None], self._run_normalised, self._genre_avg)
            channels = self._rated(self._channels(y), rates)[0]  # (P,)
        else:
            channels = self._channels(self._step_normalised(x))
        joints, root, self.root_state = decode_frame(channels, self.skeleton, self.root_state)
        if self.rig is not None:
            joints = self.rig.apply(joints)
        return joints, root

    def _step_normalised(self, x: np.ndarray) -> np.ndarray:
        """One step of the model on a normalised frame (F,) -> normalised pose (P,)."""
        if self.fast is not None:
            return self.fast.step(x, self.state)
        import torch

        if self._context is not None:
            x = np.concatenate([x, self._context.update(x)])
        draws = self._draws.next()
        with torch.inference_mode():
            y, self.state = self.model.step(
                torch.from_numpy(x), self.state, temperature=self._temperature, draws=draws
            )
        return y.numpy()

    def generate(
        self, features: np.ndarray, seed: int | None = 0
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Raw features (T, F) -> joints (T, J, D) and root (T, 3) | None, from a fresh stream.

        ``seed`` as in ``reset`` (default 0: the same dance every call); the current
        temperature applies.

        ``reset(seed)`` then ``run(features)``; without a compiled step, ``DanceModel.generate``
        over the whole song (the same ``_step``, unrolled by PyTorch).
        """
        self.reset(seed)
        if self.fast is not None or self.samples or self._context is not None:
            return self.run(features)
        import torch

        x = self._normalise(self._check(features))
        with torch.inference_mode():
            y = self.model.generate(torch.from_numpy(x)).numpy()
        return self._poses(y)

    def run(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Continue the stream over raw features (T, F) -> joints (T, J, D), root (T, 3) | None.

        Runs the live step frame after frame: ``FastStep.run``, the compiled step looping over
        the frames inside one call (it releases the GIL), where the architecture has it (bit for
        bit what ``step`` gives frame by frame), else ``DanceModel.step`` frame by frame. Calling ``run`` on consecutive pieces of a song continues the dance from
        where the last piece ended (model state, heading and position), so an offline replay
        can step the model while the next piece of music is still being decoded.
        """
        x = self._normalise(self._check(features))  # (T, F): the same numbers frame by frame
        if self._clock is not None:
            y, rates = self._clock.advance(x, self._run_normalised, self._genre_avg)
            return self._poses(y.reshape(len(x), len(self._pmean)), rates)
        return self._poses(self._run_normalised(x))

    def _run_normalised(self, x: np.ndarray) -> np.ndarray:
        """The model stepped over normalised frames (T, F) -> normalised poses (T, P)."""
        if self.fast is not None:
            return self.fast.run(x, self.state)
        y = np.stack([self._step_normalised(row) for row in x] or [self._pmean[:0]])
        return y.reshape(len(x), len(self._pmean))

    def _genre_avg(self) -> np.ndarray:
        """The stream's steady genre reading now (G,), for the tempo clock."""
        if isinstance(self.state, FastState):
            return self.state.genre_avg
        return self.state["genre_avg"][0].numpy()

    def _rated(self, channels: np.ndarray, rates: np.ndarray) -> np.ndarray:
        """Channels (T, P) of frames the tempo clock showed at ``rates`` (T,): the root's change
        per frame is ``rate`` internal steps' (the same array where every rate is 1)."""
        if not len(self._root_deltas) or (rates == 1.0).all():
            return channels
        out = channels.copy()
        out[:, self._root_deltas] *= rates[:, None]
        return out

    def _check(self, features: np.ndarray) -> np.ndarray:
        f = np.asarray(features, dtype=np.float32)
        if f.ndim != 2 or f.shape[1] != len(self._fmean):
            raise ValueError(f"features of shape {f.shape}, expected (T, {len(self._fmean)})")
        return f

    def _poses(
        self, y: np.ndarray, rates: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Normalised model output (T, P) -> joints and root, continuing the root's heading; with
        the tempo clock's ``rates`` (T,) the root's changes are scaled (``_rated``)."""
        channels = self._channels(y)  # (T, P)
        if rates is not None:
            channels = self._rated(channels, rates)
        joints, root, self.root_state = decode_channels(channels, self.skeleton, self.root_state)
        if self.rig is not None:
            joints = self.rig.apply(joints)
        return joints, root


def load_dancer(
    path: str | os.PathLike = DEFAULT_MODEL,
    *,
    skeleton: str | None = None,
    feature_config: FeatureConfig | None = None,
    threads: int | None = 1,
    rigid: bool = True,
    fast: bool = True,
) -> Dancer:
    """Load a checkpoint (see ``load_checkpoint``) into a ``Dancer``, without torch where the
    architecture has a compiled step (``reader="numpy"``)."""
    return Dancer(
        load_checkpoint(path, skeleton=skeleton, feature_config=feature_config, reader="numpy"),
        threads=threads,
        rigid=rigid,
        fast=fast,
    )
