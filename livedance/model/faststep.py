"""The LSTM models' ``step`` for one stream, compiled: the same arithmetic as ``DanceModel._step``.

At batch 1 eager PyTorch spends almost all of a step on per-operation overhead (some 100 small
operations per frame, 3-20 us each on a slow core), not on arithmetic, and numpy still pays
about 2 us for each of its ~70 calls. ``FastStep`` runs the very same network, with the trained
weights as float32 arrays, in one function compiled by numba (``livedance.stepkernel``): no
call per operation, nothing allocated per frame, one thread. A few algebraic shortcuts change
no result beyond float rounding:

- self-attention is linear in each window row before the softmax, so every row's query, key and
  output-projected value (output bias folded in: softmax rows sum to 1) are computed once, by
  one product, when the row enters the window, and kept in a ring buffer next to it (attention
  does not depend on the order of the rows, so the ring needs no shifting);
- the decoder attention's query and key projections are one (H, H) matrix
  (``(K Wk^T) (Wq h + b) = K (Wk^T Wq h + Wk^T b)``), applied to the decoder's top state in the
  same product as the output layer (both read it), one step ahead;
- ``tanh(x) = 2 sigmoid(2x) - 1``, so every activation is one vectorised ``exp``.

``FastStep.run`` steps through any number of frames; ``FastStep.step`` is ``run`` on one frame,
so the live step and offline generation run one compiled code path. It serves the recurrent
architectures (``lstm-sa``, ``lstm``, ``am``); ``tests/test_faststep.py`` checks it against
``DanceModel.generate``. The compiled code is cached on disk by numba (next to this file, or in
the user's cache when that is read-only), so only the first use after an install compiles.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from livedance.features import FeatureConfig
from livedance.model.clock import BINS
from livedance.model.config import ModelConfig
from livedance.model.pieces import pace_targets
from livedance.model.sampling import CONTEXT_TAU, context_indices, context_lags, stream_key

FAST_ARCHS: tuple[str, ...] = ("lstm-sa", "lstm", "am")
_ARCH_CODE = {"lstm": 0, "am": 1, "lstm-sa": 2}


def weight_shapes(cfg: ModelConfig) -> dict[str, tuple[int, ...]]:
    """The name and shape of every weight ``DanceModel(cfg).state_dict()`` holds, for the
    recurrent architectures (``FAST_ARCHS``), without building the network (no torch);
    ``tests/test_faststep.py`` checks it against the network."""
    if cfg.arch not in FAST_ARCHS:
        raise ValueError(f"no fast step for arch {cfg.arch!r}")
    H, P = cfg.hidden, cfg.pose_dim
    shapes: dict[str, tuple[int, ...]] = {}
    if cfg.genre_input:
        C, G = cfg.context_dim, cfg.genre_input
        shapes.update(genre_w=(C, G), genre_b=(G,), genre_mean=(C,), genre_std=(C,))
    n_enc = cfg.n_features + cfg.context_dim + cfg.genre_input + P
    n_dec = H + (P if cfg.pose_to_decoder else 0) + (cfg.genre_input if cfg.genre_to_decoder else 0)
    for name, n_in, layers in (
        ("encoder", n_enc, cfg.enc_layers),
        ("decoder", n_dec, cfg.dec_layers),
    ):
        for i in range(layers):
            shapes[f"{name}.gates.{i}.weight"] = (4 * H, (n_in if i == 0 else H) + H)
            shapes[f"{name}.gates.{i}.bias"] = (4 * H,)
    if cfg.arch == "lstm-sa":
        shapes.update({"self_attn.qkv.weight": (3 * H, H), "self_attn.qkv.bias": (3 * H,),
                       "self_attn.proj.weight": (H, H), "self_attn.proj.bias": (H,)})  # fmt: skip
    if cfg.arch in ("lstm-sa", "am"):
        shapes.update({"attn.q.weight": (H, H), "attn.q.bias": (H,), "attn.k.weight": (H, H)})
    shapes.update({"head.weight": (cfg.head_dim, H), "head.bias": (cfg.head_dim,)})
    if cfg.pieces:
        shapes.update(
            piece_book=(cfg.pieces * cfg.piece_members, cfg.piece_length + 1, P),
            piece_fade=(cfg.piece_length,),
        )
        if cfg.piece_fade:
            shapes.update(piece_join=(P,))
        if cfg.piece_genre:
            shapes.update(piece_genre=(cfg.pieces, cfg.genre_input))
        if cfg.piece_song:
            shapes.update(piece_song=(cfg.pieces, cfg.piece_songs))
            shapes.update(song_context=(cfg.piece_songs, cfg.context_dim))
        if cfg.piece_pace:
            shapes.update(piece_speed=(cfg.pieces,), pace_weights=(3, P), pace_ref=(1,))
        if cfg.piece_pace_genre:
            shapes["pace_genre_ref"] = (cfg.genre_input,)
        if cfg.piece_genre_hold:
            shapes["genre_lean_ref"] = (cfg.genre_input,)
        if cfg.piece_next:
            shapes.update(piece_next=(cfg.pieces, cfg.pieces))
        if cfg.piece_phase:
            shapes.update(piece_phase=(cfg.pieces * cfg.piece_members, 4))
            shapes.update(phase_genres=(cfg.genre_input,))
        if cfg.tempo_follow:
            shapes.update(tempo_template=(cfg.genre_input, BINS), tempo_genres=(cfg.genre_input,))
    if cfg.genres:
        shapes.update({"genre_head.weight": (cfg.genres, H), "genre_head.bias": (cfg.genres,)})
    return shapes


def _f32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


class _Stack:
    """Stacked LSTM weights, transposed for ``x @ w``, split into input and recurrent rows."""

    def __init__(self, weights: Mapping[str, np.ndarray], name: str, layers: int, H: int) -> None:
        self.H = H
        self.layers = layers
        xs, hs, bs = [], [], []
        for i in range(layers):
            w = _f32(weights[f"{name}.gates.{i}.weight"].T)  # (n + H, 4H): rows of the input, of h
            xs.append(np.ascontiguousarray(w[:-H]))
            hs.append(np.ascontiguousarray(w[-H:]))
            bs.append(_f32(weights[f"{name}.gates.{i}.bias"]))
        deeper_x = np.stack(xs[1:]) if self.layers > 1 else np.zeros((0, H, 4 * H), np.float32)
        deeper_h = np.stack(hs[1:]) if self.layers > 1 else np.zeros((0, H, 4 * H), np.float32)
        self.weights = (xs[0], hs[0], deeper_x, deeper_h)
        self.bias = np.stack(bs)  # (layers, 4H)


class FastState:
    """Where one stream stands: LSTM states, the attention ring, the next query, the last pose."""

    def __init__(self, fs: FastStep) -> None:
        H, L, P = fs.H, fs.lookback, fs.P
        self.enc_h = np.zeros((fs.enc.layers, H), np.float32)
        self.enc_c = np.zeros((fs.enc.layers, H), np.float32)
        self.dec_h = np.zeros((fs.dec.layers, H), np.float32)
        self.dec_c = np.zeros((fs.dec.layers, H), np.float32)
        self.prev = np.zeros(P, np.float32)  # the fed-back pose
        self.r = fs.head_b[
            fs.n_head :
        ].copy()  # a fresh decoder state is zeros: the query's bias alone
        self.pos = np.zeros(1, np.int64)  # next ring row to overwrite
        self.window = np.zeros((L, H), np.float32)  # encoder outputs, ring of L rows
        # per row [query (scaled), key, value through the output projection + its bias];
        # rows that entered as zeros (a fresh window) project to the biases alone
        self.qkv = np.broadcast_to(fs.qkv_b, (L, len(fs.qkv_b))).copy()
        self.temperature = np.ones(1, np.float32)  # sampling temperature (mixture head)
        self.rng = np.array([stream_key(0), 0], np.uint64)  # stream key, frames drawn
        self.zs = np.zeros(fs.P + 1)  # the draws, smoothed across frames (sampling.Draws)
        self.piece = np.array([-1, 0], np.int64)  # a piece head: the piece danced (-1: none
        #   yet), the frame of it next
        self.piece_off = np.zeros(P, np.float32)  # ... and the join offset
        self.piece_vel = np.zeros(P, np.float32)  # ... and the last frame-to-frame change
        self.pace = fs.pace_ref.copy()  # ... and the pace prior's average pace: the data's
        self.genre_lean = fs.lean_targets.copy()  # ... the pieces' lean: on target to start
        self.genre_avg = np.zeros(len(fs.pace_targets), np.float32)  # ... the steady genre
        C, NL, W = len(fs.ctx_ch), len(fs.ctx_lags), fs.ctx_window
        self.ctx_mean = np.zeros(C)  # the music context: weighted means, variances ...
        self.ctx_var = np.zeros(C)  # (a window: the sums of the values, of their squares ...)
        self.ctx_cov = np.zeros((C, NL))  # ... lagged covariances (products)
        L = W if W else (int(fs.ctx_lags[-1]) if NL else 0)
        self.ctx_ring = np.zeros((C, L + 1))  # centred values (a window: the values)
        self.ctx_pos = np.zeros(2, np.int64)  # newest ring column, frames seen
        nf = fs.F if NL and fs.context_means else 0
        self.ctx_fmean = np.zeros(nf)  # every feature's weighted mean (a window: sum)
        self.ctx_fring = np.zeros((nf if W else 0, W + 1))  # a window: every feature's values
        self.ctx_fsq = np.zeros(nf if W and fs.context_stds else 0)  # ... and sums of squares

    def seed(self, seed: int) -> None:
        """Draw from the stream of ``seed``, from its start."""
        self.rng[:] = (stream_key(seed), 0)


class FastStep:
    """``DanceModel._step`` for one stream, compiled; see the module docstring."""

    def __init__(self, model, weights: Mapping[str, np.ndarray] | None = None) -> None:
        """``FastStep(config, weights)``: a ``ModelConfig`` and its state dict as arrays (what
        ``load_checkpoint`` reads without torch), or ``FastStep(model)`` for a ``DanceModel``."""
        if weights is None:  # a DanceModel: its weights as float64 arrays
            cfg = model.config
            weights = {k: v.detach().cpu().double().numpy() for k, v in model.state_dict().items()}
        else:
            cfg = model
        if cfg.arch not in FAST_ARCHS:
            raise ValueError(f"no fast step for arch {cfg.arch!r}")

        def w(name: str) -> np.ndarray:
            return np.asarray(weights[name], dtype=np.float64)

        self.arch = cfg.arch
        self.config = cfg
        self.H, self.lookback, self.P, self.F = (
            cfg.hidden,
            cfg.lookback,
            cfg.pose_dim,
            cfg.n_features,
        )
        H = self.H
        scale = 1.0 / math.sqrt(H)  # the attentions' scale (network.SelfAttention, QueryAttention)
        self.residual = cfg.mixture_change if cfg.mixtures else cfg.residual
        self.K = cfg.mixtures
        self.rho = float(cfg.draw_smoothing)
        self.feed_noise = float(cfg.feedback_noise)
        self.n_head = cfg.head_dim
        if cfg.context:
            self.ctx_ch = context_indices(FeatureConfig().names)
            if cfg.n_features != FeatureConfig().dim:
                raise ValueError("a music context needs the features of FeatureConfig()")
        else:
            self.ctx_ch = np.zeros(0, np.int64)
        self.ctx_lags = context_lags(cfg.context)
        self.ctx_a = float(np.exp(-1.0 / CONTEXT_TAU))
        self.context_means = cfg.context_means
        self.ctx_window = int(cfg.context_window)
        self.context_stds = cfg.context_stds
        if cfg.genre_input:
            self.genre_w = _f32(w("genre_w"))  # (C, G)
            self.genre_b = _f32(w("genre_b"))
            self.genre_mean = _f32(w("genre_mean"))
            self.genre_std = _f32(w("genre_std"))
        else:
            self.genre_w = np.zeros((0, 0), np.float32)
            self.genre_b = np.zeros(0, np.float32)
            self.genre_mean = np.zeros(0, np.float32)
            self.genre_std = np.zeros(0, np.float32)
        self.pose_to_decoder = cfg.pose_to_decoder
        self.piece_temperature = float(cfg.piece_temperature)
        self.members = int(cfg.piece_members)
        self.piece_velocity = float(cfg.piece_velocity)
        self.piece_match = float(cfg.piece_match)
        self.piece_genre_w = float(cfg.piece_genre)
        self.piece_genre_w0 = float(cfg.piece_genre_start)  # ... growing from this (a ramp)
        self.piece_genre_k = float(cfg.piece_genre_ramp)  # ... with this power of the reading
        self.piece_genre = (  # (Q, G): how typical each piece is of each genre
            _f32(w("piece_genre")) if cfg.piece_genre else np.zeros((0, 0), np.float32)
        )
        self.piece_song_w = float(cfg.piece_song)
        self.piece_song = (  # (Q, S): how typical each piece is of each training song
            _f32(w("piece_song")) if cfg.piece_song else np.zeros((0, 0), np.float32)
        )
        self.song_context = (  # (S, C): how each training song sounds
            _f32(w("song_context")) if cfg.piece_song else np.zeros((0, 0), np.float32)
        )
        self.piece_next_w = float(cfg.piece_next)
        self.next_release = float(cfg.piece_next_release)  # ... off for another genre's piece
        self.piece_next = (  # (Q, Q): how often each piece follows each
            _f32(w("piece_next")) if cfg.piece_next else np.zeros((0, 0), np.float32)
        )
        self.piece_phase_w = float(cfg.piece_phase)
        self.piece_phase_m = float(cfg.piece_phase_member)  # ... in the member's choice too
        self.piece_phase = (  # (rows, 4): where in its dance's bar each row starts and ends
            _f32(w("piece_phase")) if cfg.piece_phase else np.zeros((0, 4), np.float32)
        )
        self.phase_genres = (  # (G,): 1 for a genre whose dances have a clear bar
            _f32(w("phase_genres")) if cfg.piece_phase else np.zeros(0, np.float32)
        )
        pace = bool(cfg.piece_pace)
        self.piece_pace_w = float(cfg.piece_pace)
        self.pace_band = float(cfg.piece_pace_band)
        self.pace_a = float(np.float32(math.exp(-1.0 / cfg.piece_pace_tau)))
        self.piece_speed = _f32(w("piece_speed")) if pace else np.zeros(0, np.float32)
        self.pace_weights = _f32(w("pace_weights")) if pace else np.zeros((3, 0), np.float32)
        self.pace_ref = _f32(w("pace_ref")) if pace else np.ones(1, np.float32)
        self.pace_targets = (  # (G,): the pace prior's reference while each genre is named
            pace_targets(self.pace_ref, w("pace_genre_ref"), cfg.piece_pace_genre)
            if cfg.piece_pace_genre
            else np.zeros(0, np.float32)
        )
        self.pace_genre_a = float(np.float32(math.exp(-1.0 / cfg.piece_pace_genre_tau)))
        self.hold_w = float(cfg.piece_genre_hold)
        self.lean_targets = (  # (G,): the lean the genre hold holds a stream to, per genre
            _f32(w("genre_lean_ref")) * np.float32(cfg.piece_genre_hold_share)
            if cfg.piece_genre_hold
            else np.zeros(0, np.float32)
        )
        self.lean_a = float(np.float32(math.exp(-1.0 / cfg.piece_genre_hold_tau)))
        if cfg.pieces:
            self.book = _f32(w("piece_book"))  # (Q, length + 1, P)
            self.piece_fade = _f32(w("piece_fade"))  # (length,)
            self.piece_join = (
                _f32(w("piece_join")) if cfg.piece_fade else np.ones(self.P, np.float32)
            )
        else:
            self.book = np.zeros((0, 1, self.P), np.float32)
            self.piece_fade = np.ones(1, np.float32)
            self.piece_join = np.ones(self.P, np.float32)
        self.enc = _Stack(weights, "encoder", cfg.enc_layers, H)
        self.dec = _Stack(weights, "decoder", cfg.dec_layers, H)
        hw, hb = w("head.weight"), w("head.bias")  # (P, H), (P,)
        cols_w, cols_b = [hw.T], [hb]
        if cfg.arch in ("lstm-sa", "am"):
            wq, bq, wk = w("attn.q.weight"), w("attn.q.bias"), w("attn.k.weight")
            cols_w.append(scale * (wq.T @ wk))  # h -> query over the keys, (H, H)
            cols_b.append(scale * (bq @ wk))
        self.head_w = _f32(np.hstack(cols_w))  # (H, P [+ H])
        self.head_b = _f32(np.concatenate(cols_b))
        if cfg.arch == "lstm-sa":
            wt, b = w("self_attn.qkv.weight"), w("self_attn.qkv.bias")
            wp, bp = w("self_attn.proj.weight"), w("self_attn.proj.bias")
            wq, wk, wv = wt[:H] * scale, wt[H : 2 * H], wt[2 * H :]
            bq, bk, bv = b[:H] * scale, b[H : 2 * H], b[2 * H :]
            self.qkv_w = _f32(np.hstack([wq.T, wk.T, (wp @ wv).T]))  # (H, 3H)
            self.qkv_b = _f32(np.concatenate([bq, bk, wp @ bv + bp]))
        else:
            self.qkv_w = np.zeros((H, 0), np.float32)
            self.qkv_b = np.zeros(0, np.float32)
        self._code = _ARCH_CODE[cfg.arch]
        from livedance.model.kernel import run_frames

        self._run = run_frames
        self.run(np.zeros((1, self.F), np.float32), self.init_state())  # compile or load now

    def init_state(self) -> FastState:
        return FastState(self)

    def run(self, frames: np.ndarray, st: FastState) -> np.ndarray:
        """Normalised features (T, F) float32 -> normalised poses (T, P); updates ``st``."""
        frames = np.ascontiguousarray(frames, dtype=np.float32)
        out = np.empty((len(frames), self.P), np.float32)
        self._run(
            frames,
            out,
            self._code,
            self.residual,
            self.pose_to_decoder,
            self.enc.weights,
            self.enc.bias,
            st.enc_h,
            st.enc_c,
            self.dec.weights,
            self.dec.bias,
            st.dec_h,
            st.dec_c,
            self.head_w,
            self.head_b,
            self.qkv_w,
            self.qkv_b,
            st.window,
            st.qkv,
            st.r,
            st.prev,
            st.pos,
            self.K,
            st.temperature,
            st.rng,
            st.zs,
            self.rho,
            self.feed_noise,
            self.ctx_ch,
            self.ctx_lags,
            self.ctx_a,
            st.ctx_mean,
            st.ctx_var,
            st.ctx_cov,
            st.ctx_ring,
            st.ctx_pos,
            st.ctx_fmean,
            self.ctx_window,
            st.ctx_fring,
            st.ctx_fsq,
            self.genre_w,
            self.genre_b,
            self.genre_mean,
            self.genre_std,
            self.book,
            self.piece_fade,
            self.piece_join,
            self.members,
            st.piece,
            st.piece_off,
            st.piece_vel,
            self.piece_velocity,
            self.piece_temperature,
            self.piece_match,
            self.piece_genre,
            self.piece_genre_w,
            self.piece_genre_w0,
            self.piece_genre_k,
            self.hold_w,
            self.lean_targets,
            self.lean_a,
            st.genre_lean,
            self.piece_song,
            self.song_context,
            self.piece_song_w,
            self.piece_speed,
            self.pace_weights,
            self.pace_ref,
            self.piece_pace_w,
            self.pace_band,
            self.pace_a,
            st.pace,
            self.pace_targets,
            self.pace_genre_a,
            st.genre_avg,
            self.piece_next,
            self.piece_next_w,
            self.next_release,
            self.piece_phase,
            self.piece_phase_w,
            self.piece_phase_m,
            self.phase_genres,
        )
        return out

    def step(self, music: np.ndarray, st: FastState) -> np.ndarray:
        """Normalised features (F,) float32 -> normalised pose (P,); updates ``st`` in place."""
        return self.run(music[None], st)[0]


def warm_up() -> None:
    """Compile (or load from numba's cache) the step, so that the first real use starts at once."""
    rng = np.random.default_rng(0)
    for cfg in (
        ModelConfig(arch="lstm-sa", hidden=8, lookback=2),
        ModelConfig(arch="lstm-sa", hidden=8, lookback=2, mixtures=2, context=2),
        ModelConfig(arch="lstm-sa", hidden=8, lookback=2, pieces=3, piece_length=2),
    ):
        weights = {k: rng.normal(0, 0.1, s) for k, s in weight_shapes(cfg).items()}
        FastStep(cfg, weights)


def fast_step_for(model) -> FastStep | None:
    """A ``FastStep`` for ``model`` (a ``DanceModel``) when its architecture has one, else None."""
    return FastStep(model) if model.config.arch in FAST_ARCHS else None


__all__ = ["FAST_ARCHS", "FastState", "FastStep", "fast_step_for", "warm_up", "weight_shapes"]
