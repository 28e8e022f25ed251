"""The dance models: LSTM-SA (Qi, Liu and Sun 2019) and its four baselines behind one interface.

Every architecture is a stateful, one-frame-at-a-time network: at frame ``t`` it reads the music
feature vector of frame ``t`` and its own pose of frame ``t - 1`` and emits the pose of frame
``t``. What it remembers of the past lives in a small state (LSTM cells and ring buffers of the
last ``lookback`` frames), so a step costs the same however long the stream runs.

- ``forward(features, targets, ...) -> (output, loss)`` unrolls that step over training chunks;
  ``teacher`` chooses per frame whether the fed-back pose is the ground truth (teacher forcing)
  or the model's own output (auto-conditioning).
- ``step(feature_frame, state) -> (pose, state)`` is the live path; ``generate(features)`` the
  offline one. Both run the very same ``_step`` as training.

All tensors are normalised (zero mean, unit variance per channel); ``livedance.checkpoint``
holds the statistics and converts to skeleton units.

LSTM-SA: the encoder (3 LSTM layers of 128) reads music + past pose; self-attention runs over its
states of the last ``lookback`` frames; the decoder attends over those with its own top state as
the query and feeds the context through 3 LSTM layers of 128 and a dense layer to the pose.
Two deliberate differences from the paper, both measured:

- The encoder LSTM runs *statefully* over the stream and keeps its last ``lookback`` outputs in
  a ring buffer, instead of re-reading the window from a zero state at every frame. Attention
  sees exactly the same window; a step costs 3 encoder LSTM cells instead of 45, which is what
  makes a few hundred times real time possible on one CPU thread.
- ``pose_to_decoder``: the decoder reads the fed-back pose next to the attention context. Without
  it the model had not even learned to continue the previous pose after 6 minutes of training
  (teacher-forced loss 0.84 against 0.03 for copying the last frame) and froze. The output stays
  an absolute pose (``residual`` False): a residual output drifted off within minutes of free
  generation (bones metres long), while the bounded LSTM output cannot run away.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn import functional as F

from livedance.model.clock import BINS
from livedance.model.config import ARCHS, ModelConfig
from livedance.model.pieces import draw_piece, fade, pace_targets
from livedance.model.sampling import (
    LOG_SIGMA_MAX,
    LOG_SIGMA_MIN,
    sample_mixture,
)

State = dict[str, Tensor]


class LSTMStack(nn.Module):
    """Stacked LSTM cells stepped one frame at a time (cheaper per call than ``nn.LSTM``)."""

    def __init__(self, n_in: int, hidden: int, layers: int) -> None:
        super().__init__()
        self.hidden = hidden
        self.gates = nn.ModuleList(
            nn.Linear((n_in if i == 0 else hidden) + hidden, 4 * hidden) for i in range(layers)
        )
        for lin in self.gates:  # forget-gate bias 1: remember by default
            with torch.no_grad():
                lin.bias[hidden : 2 * hidden].fill_(1.0)

    def init_state(self, batch: int) -> list[Tensor]:
        z = torch.zeros(batch, self.hidden)
        return [z] * (2 * len(self.gates))  # h0, c0, h1, c1, ...

    def step(self, x: Tensor, state: list[Tensor]) -> tuple[Tensor, list[Tensor]]:
        """x (B, n_in), state [h, c] per layer -> top output (B, H), new state.

        Gate layout is (input, forget, output | cell) so one sigmoid covers three gates.
        """
        H = self.hidden
        new: list[Tensor] = []
        for i, lin in enumerate(self.gates):
            h, c = state[2 * i], state[2 * i + 1]
            g = F.linear(torch.cat([x, h], dim=1), lin.weight, lin.bias)  # (B, 4H)
            s = torch.sigmoid(g[:, : 3 * H])  # (B, 3H): input, forget, output gates
            c = s[:, H : 2 * H] * c + s[:, :H] * torch.tanh(g[:, 3 * H :])  # (B, H)
            x = s[:, 2 * H :] * torch.tanh(c)  # (B, H)
            new += [x, c]
        return x, new


class SelfAttention(nn.Module):
    """Single-head scaled dot-product self-attention: (B, L, H) -> (B, L, H), no residual."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.qkv = nn.Linear(hidden, 3 * hidden)
        self.proj = nn.Linear(hidden, hidden)
        self.scale = 1.0 / math.sqrt(hidden)

    def forward(self, x: Tensor) -> Tensor:
        q, k, v = F.linear(x, self.qkv.weight, self.qkv.bias).chunk(3, dim=-1)  # (B, L, H) each
        w = torch.softmax(q @ k.transpose(1, 2) * self.scale, dim=-1)  # (B, L, L)
        return F.linear(w @ v, self.proj.weight, self.proj.bias)  # (B, L, H)


class QueryAttention(nn.Module):
    """Attention of one query over a window: q (B, H), keys (B, L, H) -> context (B, H)."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.q = nn.Linear(hidden, hidden)
        self.k = nn.Linear(hidden, hidden, bias=False)
        self.scale = 1.0 / math.sqrt(hidden)

    def forward(self, query: Tensor, keys: Tensor) -> Tensor:
        q = F.linear(query, self.q.weight, self.q.bias).unsqueeze(2)  # (B, H, 1)
        w = torch.softmax((F.linear(keys, self.k.weight) @ q) * self.scale, dim=1)  # (B, L, 1)
        return (w * keys).sum(dim=1)  # (B, H)


class SABlock(nn.Module):
    """Transformer-style block of the `sa` baseline: self-attention then an MLP, pre-norm."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(hidden)
        self.attn = SelfAttention(hidden)
        self.norm2 = nn.LayerNorm(hidden)
        self.mlp = nn.Sequential(
            nn.Linear(hidden, 2 * hidden), nn.GELU(), nn.Linear(2 * hidden, hidden)
        )

    def forward(self, x: Tensor) -> Tensor:
        x = x + self.attn(self.norm1(x))  # (B, L, H)
        return x + self.mlp(self.norm2(x))


def _push(buf: Tensor, x: Tensor) -> Tensor:
    """Ring buffer as a shifted window: buf (B, L, C), x (B, C) -> (B, L, C), newest last."""
    return torch.cat([buf[:, 1:], x.unsqueeze(1)], dim=1)


def masked_mse(pred: Tensor, target: Tensor, mask: Tensor | None = None) -> Tensor:
    """MSEM: mean squared error over the points where ``mask`` is True (all if None).

    Masked points contribute nothing, neither to the sum nor to the count; an all-False mask
    gives 0.
    """
    err = (pred - target) ** 2
    if mask is None:
        return err.mean()
    m = mask.to(err.dtype)
    return (err * m).sum() / m.sum().clamp(min=1.0)


def speed_error(pred: Tensor, target: Tensor, mask: Tensor | None = None, lag: int = 1) -> Tensor:
    """Squared relative error of the mean speed per chunk and channel: (B, T, P) -> scalar.

    The speed is the mean absolute change over ``lag`` frames (per frame) over the chunk; the
    error is divided by the batch's mean true speed of that channel, so 1.0 means "off by the
    typical speed". With ``lag`` 1 a frame-to-frame zigzag counts as speed; over ``lag`` frames
    a tremble whose period divides ``lag`` cancels out (a slower one still counts: run E6 of
    the model card).
    """
    dp = (pred[:, lag:] - pred[:, :-lag]).abs() / lag  # (B, T-lag, P)
    dt = (target[:, lag:] - target[:, :-lag]).abs() / lag
    if mask is None:
        m = torch.ones_like(dp)
    else:
        m = (mask[:, lag:] & mask[:, :-lag]).to(dp.dtype)
    n = m.sum(1)  # (B, P)
    sp = (dp * m).sum(1) / n.clamp(min=1.0)  # (B, P)
    st = (dt * m).sum(1) / n.clamp(min=1.0)
    scale = st.detach().mean(0, keepdim=True) + 1e-3  # (1, P)
    valid = (n > 0).to(dp.dtype)
    return (((sp - st) / scale) ** 2 * valid).sum() / valid.sum().clamp(min=1.0)


class DanceModel(nn.Module):
    """One of ``ARCHS``, stepped one frame at a time; see the module docstring."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = cfg = config
        H, n_in = cfg.hidden, cfg.n_features + cfg.context_dim + cfg.genre_input + cfg.pose_dim
        self.drop = nn.Dropout(cfg.dropout)
        self.n_in = n_in
        if cfg.genre_input:  # the fixed genre estimator (set by training, stored with weights)
            C, G = cfg.context_dim, cfg.genre_input
            self.register_buffer("genre_w", torch.zeros(C, G))
            self.register_buffer("genre_b", torch.zeros(G))
            self.register_buffer("genre_mean", torch.zeros(C))
            self.register_buffer("genre_std", torch.ones(C))
        if cfg.arch in ("lstm-sa", "lstm", "am"):
            self.encoder = LSTMStack(n_in, H, cfg.enc_layers)
            n_dec = H + (cfg.pose_dim if cfg.pose_to_decoder else 0)
            n_dec += cfg.genre_input if cfg.genre_to_decoder else 0
            self.decoder = LSTMStack(n_dec, H, cfg.dec_layers)
            if cfg.arch == "lstm-sa":
                self.self_attn = SelfAttention(H)
            if cfg.arch in ("lstm-sa", "am"):
                self.attn = QueryAttention(H)
            self.head = nn.Linear(H, cfg.head_dim)
            if cfg.mixtures:  # start as a narrow mixture (around "keep the pose" for changes)
                with torch.no_grad():
                    K, P = cfg.mixtures, cfg.pose_dim
                    if cfg.mixture_change:
                        self.head.weight[K : K + K * P].mul_(0.1)
                        self.head.bias[K : K + K * P].zero_()
                    self.head.bias[K + K * P :].fill_(-2.0)
            if cfg.genres:
                self.genre_head = nn.Linear(H, cfg.genres)
            if cfg.pieces:  # the codebook of motion pieces (set by training, stored with weights)
                W = cfg.piece_length + 1
                rows = cfg.pieces * cfg.piece_members  # the members of a piece are rows together
                self.register_buffer("piece_book", torch.zeros(rows, W, cfg.pose_dim))
                fading = fade(cfg.piece_length, cfg.piece_fade)
                self.register_buffer("piece_fade", torch.from_numpy(fading))
                if cfg.piece_fade:  # the channels joined on (set by training: not velocities)
                    self.register_buffer("piece_join", torch.ones(cfg.pose_dim))
                if cfg.piece_genre:  # how typical each piece is of each genre (set by training)
                    self.register_buffer("piece_genre", torch.zeros(cfg.pieces, cfg.genre_input))
                if cfg.piece_song:  # ... of each training song, and how each song sounds
                    if not cfg.piece_songs:
                        raise ValueError("piece_song needs piece_songs (livedance train sets it)")
                    S, C = cfg.piece_songs, cfg.context_dim
                    self.register_buffer("piece_song", torch.zeros(cfg.pieces, S))
                    self.register_buffer("song_context", torch.zeros(S, C))
                if cfg.piece_next:  # how often each piece follows each (set by training)
                    self.register_buffer("piece_next", torch.zeros(cfg.pieces, cfg.pieces))
                if cfg.piece_phase:  # where in its dance's bar each row starts and ends, and
                    self.register_buffer("piece_phase", torch.zeros(rows, 4))  # ... which genres'
                    self.register_buffer("phase_genres", torch.zeros(cfg.genre_input))  # bars
                if cfg.tempo_follow:  # each genre's songs' onset repeats, and which read well
                    self.register_buffer("tempo_template", torch.zeros(cfg.genre_input, BINS))
                    self.register_buffer("tempo_genres", torch.zeros(cfg.genre_input))
                if cfg.piece_pace:  # each piece's pace, what a pace is measured with, the data's
                    self.register_buffer("piece_speed", torch.zeros(cfg.pieces))
                    self.register_buffer("pace_weights", torch.zeros(3, cfg.pose_dim))
                    self.register_buffer("pace_ref", torch.ones(1))
                if cfg.piece_pace_genre:  # ... and each genre's dances' (set by training)
                    self.register_buffer("pace_genre_ref", torch.ones(cfg.genre_input))
                if cfg.piece_genre_hold:  # how far each genre's dances lean to it (training)
                    self.register_buffer("genre_lean_ref", torch.zeros(cfg.genre_input))
        elif cfg.arch == "sa":
            self.embed = nn.Linear(n_in, H)
            self.pos = nn.Parameter(torch.randn(cfg.lookback, H) * 0.02)
            self.blocks = nn.ModuleList(SABlock(H) for _ in range(cfg.sa_blocks))
            self.norm = nn.LayerNorm(H)
            self.head = nn.Linear(H, cfg.pose_dim)
        else:  # cnn
            layers: list[nn.Module] = []
            for i in range(cfg.cnn_layers):
                layers += [nn.Conv1d(n_in if i == 0 else H, H, cfg.kernel), nn.ReLU()]
            self.convs = nn.Sequential(*layers)
            out_len = cfg.lookback - cfg.cnn_layers * (cfg.kernel - 1)
            self.head = nn.Linear(H * out_len, cfg.pose_dim)

    # ---- state -------------------------------------------------------------------------

    def init_state(self, batch: int = 1) -> State:
        """The state of a fresh stream: empty windows, zero LSTM cells, mean pose (zeros)."""
        cfg = self.config
        dev = next(self.parameters()).device
        st: State = {"prev": torch.zeros(batch, cfg.pose_dim, device=dev)}
        if cfg.arch in ("lstm-sa", "lstm", "am"):
            for name, stack in (("enc", self.encoder), ("dec", self.decoder)):
                for i, t in enumerate(stack.init_state(batch)):
                    st[f"{name}{i}"] = t.to(dev)
            if cfg.arch != "lstm":
                st["window"] = torch.zeros(batch, cfg.lookback, cfg.hidden, device=dev)
            if cfg.pieces:  # the piece being danced, the frame of it next, the join offset
                st["piece"] = torch.full((batch,), -1, dtype=torch.long, device=dev)  # none yet
                st["piece_at"] = torch.zeros(batch, dtype=torch.long, device=dev)
                st["piece_off"] = torch.zeros(batch, cfg.pose_dim, device=dev)
                st["piece_vel"] = torch.zeros(batch, cfg.pose_dim, device=dev)  # last change
                if cfg.piece_pace:  # the pace prior's average pace: the data's to start with
                    st["pace"] = self.pace_ref.expand(batch).clone()
                if cfg.piece_pace_genre:  # ... and the steady genre reading: none yet
                    st["genre_avg"] = torch.zeros(batch, cfg.genre_input, device=dev)
                if cfg.piece_genre_hold:  # ... and the lean of the pieces danced: on target
                    share = torch.tensor(cfg.piece_genre_hold_share)  # to start, as the pace
                    st["genre_lean"] = (self.genre_lean_ref * share).expand(batch, -1).clone()
        elif cfg.arch == "sa":
            st["window"] = torch.zeros(batch, cfg.lookback, cfg.hidden, device=dev)
        else:
            st["window"] = torch.zeros(batch, self.n_in, cfg.lookback, device=dev)
        return st

    @staticmethod
    def _stack_state(st: State, name: str, n: int) -> list[Tensor]:
        return [st[f"{name}{i}"] for i in range(2 * n)]

    # ---- one frame ---------------------------------------------------------------------

    def _step(
        self, music: Tensor, prev: Tensor, st: State, genre_p: Tensor | None = None
    ) -> tuple[Tensor, State]:
        """music (B, F + C), previous pose (B, P), state -> pose (B, P), new state. With
        ``genre_input``, ``genre_p`` is the genre estimator's output for ``music`` where the
        caller has it already (``_genre_p``).

        With a mixture head the output is the head's (B, K + 2 K P) parameters instead and the
        caller samples the pose (``_sample``) and stores it as ``prev``; with a piece head the
        logits (B, Q), and the caller dances the piece (``_play``).
        """
        cfg = self.config
        if cfg.genre_input:
            if genre_p is None:
                genre_p = self._genre_p(music)  # (B, G)
            music = torch.cat([music, genre_p], dim=1)  # (B, F+C+G)
        x = torch.cat([music, prev], dim=1)  # (B, F+C+G+P)
        new: State = {}
        if cfg.arch in ("lstm-sa", "lstm", "am"):
            e, enc = self.encoder.step(x, self._stack_state(st, "enc", cfg.enc_layers))  # (B, H)
            dec_state = self._stack_state(st, "dec", cfg.dec_layers)
            if cfg.arch == "lstm":
                ctx = e  # (B, H): plain encoder-decoder
            else:
                window = _push(st["window"], e)  # (B, L, H)
                new["window"] = window
                keys = window
                if cfg.arch == "lstm-sa":
                    keys = window + self.self_attn(window)  # (B, L, H)
                ctx = self.attn.forward(dec_state[-2], keys)  # query: decoder top h -> (B, H)
            if self.training and self.config.dropout > 0:
                ctx = self.drop(ctx)
            if cfg.pose_to_decoder:
                ctx = torch.cat([ctx, prev], dim=1)  # (B, H+P)
            if cfg.genre_to_decoder:
                ctx = torch.cat([ctx, genre_p], dim=1)  # (B, H[+P]+G)
            d, dec = self.decoder.step(ctx, dec_state)  # (B, H)
            y = F.linear(d, self.head.weight, self.head.bias)  # (B, P) or (B, K + 2KP)
            if cfg.genres and self.training:
                new["genre_logits"] = self.genre_head(e)  # (B, G)
            if cfg.mixtures or cfg.pieces:
                for i, t in enumerate(enc):
                    new[f"enc{i}"] = t
                for i, t in enumerate(dec):
                    new[f"dec{i}"] = t
                return y, new
            for i, t in enumerate(enc):
                new[f"enc{i}"] = t
            for i, t in enumerate(dec):
                new[f"dec{i}"] = t
        elif cfg.arch == "sa":
            window = _push(st["window"], self.embed(x))  # (B, L, H)
            new["window"] = window
            h = window + self.pos  # (B, L, H)
            for block in self.blocks:
                h = block(h)
            y = self.head(self.norm(h[:, -1]))  # (B, P)
        else:
            window = torch.cat([st["window"][:, :, 1:], x.unsqueeze(2)], dim=2)  # (B, F+P, L)
            new["window"] = window
            y = self.head(self.convs(window).flatten(1))  # (B, P)
        if cfg.residual:
            y = prev + y  # (B, P): the network predicts the change from the fed-back pose
        new["prev"] = y
        return y, new

    def _genre_p(self, music: Tensor) -> Tensor:
        """The fixed genre estimator's probabilities (B, G) from music (B, F + C)."""
        ctx = music[:, self.config.n_features :]  # (B, C)
        z = ((ctx - self.genre_mean) / self.genre_std) @ self.genre_w + self.genre_b
        return torch.softmax(z, dim=1)

    # ---- piece head ---------------------------------------------------------------------

    def _play(
        self,
        logits: Tensor,
        prev: Tensor,
        old: State,
        new: State,
        temperature: float = 1.0,
        u: float | None = None,
        live: bool = False,
    ) -> Tensor:
        """The next frame (B, P) of the piece each row dances, into ``new`` (piece state and
        ``prev``). A row at the start of a piece draws one from ``logits`` (B, Q): with ``u`` (one
        stream: the frame's uniform of ``sampling.Draws``) exactly as the compiled step draws,
        else from torch's generator, at ``temperature`` times the model's ``piece_temperature``;
        temperature 0 takes the likeliest. With ``piece_match`` the logits are lowered by the
        continuity prior first. ``live`` (the live step, not training): the member is chosen with
        the phase prior's cost too (``piece_phase_member``). See ``livedance.pieces``.
        """
        cfg = self.config
        at, book = old["piece_at"], self.piece_book
        temperature = temperature * cfg.piece_temperature
        if cfg.piece_match:  # the continuity prior: pieces that start near the pose
            gap = prev.unsqueeze(1) - book[:: cfg.piece_members, 0].unsqueeze(0)  # (B, Q, P)
            logits = logits - cfg.piece_match * self._joined(gap * gap).mean(2)
        start = at == 0
        if u is not None:
            drawn = torch.tensor([draw_piece(logits[0].double().numpy(), temperature, u)])
        elif temperature <= 0:
            drawn = logits.argmax(1)
        else:
            drawn = torch.multinomial(torch.softmax(logits.detach() / temperature, 1), 1)[:, 0]
        M = cfg.piece_members
        if M > 1:  # the member of the drawn cluster that starts nearest the pose
            rows = drawn.unsqueeze(1) * M + torch.arange(M)  # (B, M)
            gap = prev.unsqueeze(1) - book[rows, 0]  # (B, M, P)
            cost = gap * gap
            if cfg.piece_velocity:  # ... and whose first change is nearest the dance's last
                dv = old["piece_vel"].unsqueeze(1) - (book[rows, 1] - book[rows, 0])
                cost = cost + cfg.piece_velocity * dv * dv
            total = self._joined(cost).sum(2)
            if live and cfg.piece_phase_member:  # ... and that goes on in the bar
                phase = self._phase_cost(old["piece"], new["genre_avg"]).gather(1, rows)
                total = total + phase * torch.tensor(cfg.piece_phase_member, dtype=total.dtype)
            drawn = rows.gather(1, total.argmin(1, keepdim=True))[:, 0]
        piece = torch.where(start, drawn, old["piece"])
        off = torch.where(start.unsqueeze(1), self._joined(prev - book[piece, 0]), old["piece_off"])
        frame = book[piece, at + 1] + off * self.piece_fade[at].unsqueeze(1)
        new.update(piece=piece, piece_off=off, piece_at=(at + 1) % cfg.piece_length)
        new["piece_vel"] = frame - prev
        new["prev"] = frame
        return frame

    def _genre_bias(self, genre_p: Tensor, genre_avg: Tensor | None = None) -> Tensor:
        """(B, Q) float32: ``piece_genre`` times the column of the ``piece_genre`` table of the
        genre the estimator names (its likeliest, the first of equals); with
        ``piece_genre_ramp``, the weight grows from ``piece_genre_start`` with the mass of the
        steady reading ``genre_avg`` (B, G) (this frame's), as the compiled step."""
        cfg = self.config
        table = self.piece_genre[:, genre_p.argmax(1)].T  # (B, Q)
        w = torch.tensor(cfg.piece_genre, dtype=table.dtype)
        if cfg.piece_genre_ramp:
            s = self._reading_mass(genre_avg)
            w0 = torch.tensor(cfg.piece_genre_start, dtype=table.dtype)
            k = torch.tensor(cfg.piece_genre_ramp, dtype=table.dtype)
            return table * (w0 + (w - w0) * s**k).unsqueeze(1)
        return table * w

    @staticmethod
    def _reading_mass(genre_avg: Tensor) -> Tensor:
        """(B,): the mass of the steady genre reading ``genre_avg`` (B, G), clamped to 0..1 (how
        far it has filled since a fresh stream), as the compiled step."""
        return genre_avg.sum(1).clamp(0.0, 1.0)

    def _hold_bias(self, genre_p: Tensor, lean: Tensor, piece: Tensor) -> Tensor:
        """(B, Q) float32: the genre hold at a draw: ``piece_genre_hold`` times how far the
        stream's ``lean`` (B, G) towards the genre the estimator names falls short of
        ``piece_genre_hold_share`` of the training dances' (``genre_lean_ref``), times the column
        of the ``piece_genre`` table of that genre; nothing before the first draw (``piece`` -1),
        as the compiled step."""
        cfg = self.config
        named = genre_p.argmax(1)  # (B,)
        target = self.genre_lean_ref[named] * torch.tensor(cfg.piece_genre_hold_share)
        short = torch.clamp(target - lean.gather(1, named.unsqueeze(1))[:, 0], min=0.0)  # (B,)
        w = torch.where(piece >= 0, short * torch.tensor(cfg.piece_genre_hold), 0.0)
        return self.piece_genre[:, named].T * w.unsqueeze(1)

    def _lean(self, lean: Tensor, piece: Tensor) -> Tensor:
        """The stream's lean (B, G) after a frame of ``piece`` (B,), the codebook row danced: an
        exponential average with ``piece_genre_hold_tau`` frames of the ``piece_genre`` table's
        row of its piece, as the compiled step."""
        a = torch.tensor(math.exp(-1.0 / self.config.piece_genre_hold_tau), dtype=lean.dtype)
        return a * lean + (1.0 - a) * self.piece_genre[piece // self.config.piece_members]

    def nearest_song(self, music: Tensor) -> Tensor:
        """(B,) long: the training song whose mean music context (``song_context``, normalised
        as the genre estimator's input) is nearest the music's (B, F + C) context, in squared
        distance (the first of equals), as the compiled step."""
        z = (music[:, self.config.n_features :] - self.genre_mean) / self.genre_std  # (B, C)
        gap = z.unsqueeze(1) - self.song_context.unsqueeze(0)  # (B, S, C)
        return (gap * gap).sum(2).argmin(1)

    def _song_bias(self, music: Tensor) -> Tensor:
        """(B, Q) float32: ``piece_song`` times the column of the ``piece_song`` table of the
        training song that sounds nearest (``nearest_song``), as the compiled step."""
        table = self.piece_song[:, self.nearest_song(music)].T  # (B, Q)
        return table * torch.tensor(self.config.piece_song, dtype=table.dtype)

    def _next_bias(
        self, piece: Tensor, genre_p: Tensor | None = None, genre_avg: Tensor | None = None
    ) -> Tensor:
        """(B, Q) float32: ``piece_next`` times the row of the ``piece_next`` table of the piece
        (cluster) each row dances (``piece`` (B,): its codebook row, -1 before the first draw,
        which has no prior); with ``piece_next_release`` nothing where that piece is most
        typical of another genre than the one the estimator names (``genre_p`` (B, G)) and the
        steady reading (``genre_avg``, this frame's), filled to that much of its mass, names
        too; as the compiled step."""
        cluster = torch.clamp(piece, min=0) // self.config.piece_members  # (B,)
        row = self.piece_next[cluster]  # (B, Q)
        w = torch.tensor(self.config.piece_next, dtype=row.dtype)
        on = piece >= 0
        if self.config.piece_next_release:
            named = genre_p.argmax(1)
            other = self.piece_genre[cluster].argmax(1) != named
            steady = self._reading_mass(genre_avg) >= self.config.piece_next_release
            on = on & ~(other & steady & (genre_avg.argmax(1) == named))
        return torch.where(on.unsqueeze(1), row * w, torch.zeros_like(row))

    def _pace_bias(self, pace: Tensor, genre_avg: Tensor | None = None) -> Tensor:
        """(B, Q) float32: the pace prior at a draw, from the stream's average pace (B,): minus
        ``piece_pace`` times the log ratio of the pace to the training dances' (``pace_ref``;
        with ``piece_pace_genre``, the reference of the genre ``genre_avg`` (B, G) names most:
        ``pieces.pace_targets``) beyond the band (0 inside it) times each piece's centred log
        speed, as the compiled step."""
        cfg = self.config
        ref = self.pace_ref
        if cfg.piece_pace_genre:
            targets = pace_targets(
                self.pace_ref.numpy(), self.pace_genre_ref.numpy(), cfg.piece_pace_genre
            )
            ref = torch.from_numpy(targets)[genre_avg.argmax(1)]  # (B,)
        r = torch.log(pace / ref)  # (B,)
        over = torch.clamp(r.abs() - cfg.piece_pace_band, min=0.0) * torch.sign(r)
        w = torch.tensor(cfg.piece_pace, dtype=pace.dtype)
        return -(w * over).unsqueeze(1) * self.piece_speed.unsqueeze(0)

    def _genre_avg(self, avg: Tensor, genre_p: Tensor) -> Tensor:
        """The steady genre reading (B, G) after a frame whose genre probabilities are
        ``genre_p``: an exponential average with ``piece_pace_genre_tau`` frames, from zeros (so
        the genre it names most is the same as after dividing by the weights), as the compiled
        step."""
        a = torch.tensor(math.exp(-1.0 / self.config.piece_pace_genre_tau), dtype=avg.dtype)
        return a * avg + (1.0 - a) * genre_p

    def _pace(self, pace: Tensor, change: Tensor, frame: Tensor) -> Tensor:
        """The average pace (B,) after ``frame`` (B, P), whose change from the frame before is
        ``change``: an exponential average with ``piece_pace_tau`` frames of
        ``pieces.pace_speed``, as the compiled step."""
        a = torch.tensor(math.exp(-1.0 / self.config.piece_pace_tau), dtype=pace.dtype)
        w = self.pace_weights
        moved, step = change * w[0], (frame - w[2]) * w[1]
        speed = torch.sqrt((moved * moved).sum(1) + (step * step).sum(1))
        return a * pace + (1.0 - a) * speed

    def _priors(
        self, y: Tensor, music: Tensor, genre_p: Tensor | None, old: State, new: State
    ) -> Tensor:
        """The logits (B, Q) of a draw with the priors of the live step added, in the compiled
        step's order: the genre prior (pieces of the music's genre) and its hold (harder when
        the dance has drifted from that genre's pieces), the song prior (of the
        nearest-sounding training song), the pace prior (against long fast or slow runs; its
        genre's reference from the steady reading of ``new``, this frame's) and the transition
        prior (as the dances go on), then the phase prior (on in the bar)."""
        cfg = self.config
        if cfg.piece_genre:
            y = y + self._genre_bias(genre_p, new.get("genre_avg"))
        if cfg.piece_genre_hold:
            y = y + self._hold_bias(genre_p, old["genre_lean"], old["piece"])
        if cfg.piece_song:
            y = y + self._song_bias(music)
        if cfg.piece_pace:
            y = y + self._pace_bias(old["pace"], new.get("genre_avg"))
        if cfg.piece_next:
            y = y + self._next_bias(old["piece"], genre_p, new.get("genre_avg"))
        if cfg.piece_phase:  # each piece lowered by its nearest member's cost
            cost = self._phase_cost(old["piece"], new["genre_avg"])
            least = cost.reshape(len(y), -1, cfg.piece_members).amin(2)
            y = y - least * torch.tensor(cfg.piece_phase, dtype=y.dtype)
        return y

    def _phase_cost(self, piece: Tensor, genre_avg: Tensor) -> Tensor:
        """(B, rows) float32: the phase prior's cost of each codebook row after the row each
        stream dances (``piece`` (B,); ``pieces.phase_costs``), where the steady genre reading
        ``genre_avg`` (B, G) names a genre with a bar (``phase_genres``); no cost elsewhere, nor
        before the first draw (``piece`` -1); as the compiled step."""
        t = self.piece_phase
        last = t[torch.clamp(piece, min=0)]  # (B, 4)
        cost = 1.0 - (t[:, 0].unsqueeze(0) * last[:, 2:3] + t[:, 1].unsqueeze(0) * last[:, 3:4])
        on = (piece >= 0) & (self.phase_genres[genre_avg.argmax(1)] > 0)
        return torch.where(on.unsqueeze(1), cost, torch.zeros_like(cost))

    def _joined(self, x: Tensor) -> Tensor:
        """``x`` (..., P) on the channels a join offsets only (``piece_join``; with a linear fade
        every channel)."""
        return x * self.piece_join if self.config.piece_fade else x

    def piece_labels(self, poses: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B, T) long: the piece (cluster) of the codebook window nearest the truth's frames
        t-1 .. t+length-1 (the piece to start at frame t), -1 where that window leaves the chunk
        or is not all known."""
        B, T, P = poses.shape
        n = self.config.piece_length
        labels = torch.full((B, T), -1, dtype=torch.long, device=poses.device)
        if T <= n:
            return labels
        win = poses.unfold(1, n + 1, 1).transpose(2, 3).reshape(B, T - n, -1)  # (B, T-n, W*P)
        book = self.piece_book.reshape(len(self.piece_book), -1)  # (Q, W*P)
        d = (win * win).sum(2, keepdim=True) - 2.0 * win @ book.T + (book * book).sum(1)
        best = d.argmin(2) // self.config.piece_members  # (B, T-n): the cluster, for t = 1 .. T-n
        if mask is not None:
            known = mask.all(2).to(torch.int64).unfold(1, n + 1, 1).sum(2) == n + 1
            best = torch.where(known, best, torch.full_like(best, -1))
        labels[:, 1 : T - n + 1] = best
        return labels

    # ---- mixture head -------------------------------------------------------------------

    def mixture(self, params: Tensor, prev: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Head output (B, K + 2KP), fed-back pose (B, P) -> log weights (B, K), means (B, K, P)
        and log stds (B, K, P), clamped as the compiled step clamps them."""
        K, P = self.config.mixtures, self.config.pose_dim
        logw = torch.log_softmax(params[:, :K], dim=1)
        mu = params[:, K : K + K * P].reshape(-1, K, P)
        if self.config.mixture_change:
            mu = prev.unsqueeze(1) + mu
        ls = params[:, K + K * P :].reshape(-1, K, P).clamp(LOG_SIGMA_MIN, LOG_SIGMA_MAX)
        return logw, mu, ls

    @staticmethod
    def mixture_nll(
        logw: Tensor, mu: Tensor, ls: Tensor, target: Tensor, mask: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """Negative log-likelihood of ``target`` (B, P) summed over known channels, and their
        count: (B,) each."""
        z = (target.unsqueeze(1) - mu) * torch.exp(-ls)  # (B, K, P)
        lp = -0.5 * z * z - ls - 0.5 * math.log(2 * math.pi)
        if mask is not None:
            lp = lp * mask.unsqueeze(1).to(lp.dtype)
            n = mask.to(lp.dtype).sum(1)
        else:
            n = torch.full(target.shape[:1], float(target.shape[1]))
        return -torch.logsumexp(logw + lp.sum(2), dim=1), n

    @staticmethod
    def mixture_sample(logw: Tensor, mu: Tensor, ls: Tensor, temperature: float = 1.0) -> Tensor:
        """A reparameterised draw (B, P) (the component is drawn without a gradient)."""
        if temperature <= 0:
            k = logw.argmax(1)
            return mu[torch.arange(len(mu)), k]
        k = torch.multinomial(torch.softmax(logw.detach() / temperature, 1), 1)[:, 0]
        b = torch.arange(len(mu))
        return mu[b, k] + temperature * torch.exp(ls[b, k]) * torch.randn_like(mu[:, 0])

    # ---- training ----------------------------------------------------------------------

    def forward(
        self,
        features: Tensor,
        targets: Tensor | None = None,
        *,
        mask: Tensor | None = None,
        teacher: Tensor | None = None,
        noise: float = 0.0,
        velocity_weight: float = 0.0,
        speed_weight: float = 0.0,
        speed_lag: int = 1,
        state: State | None = None,
        genre: Tensor | None = None,
        genre_weight: float = 0.0,
        final_state: list[State] | None = None,
        labels: Tensor | None = None,
    ) -> tuple[Tensor, Tensor | None]:
        """Unroll over a chunk.

        Args:
            features: (B, T, F + C) normalised music features (and the music context, when
                the model has one: ``sampling.music_context``).
            targets: (B, T, P) normalised poses, or None to generate freely.
            mask: (B, T, P) bool, True where ``targets`` is known (None: all).
            teacher: (T,) bool: at frame t feed the ground-truth pose of t-1 (True) or the
                model's own output (False). None with targets: teacher forcing throughout.
            noise: std of Gaussian noise added to the fed-back pose (both kinds) in training.
            velocity_weight: weight of the masked MSE on frame-to-frame differences.
            speed_weight: weight of the squared relative error of each channel's mean speed
                over the chunk (direction-free, so a frozen pose cannot hide in it).
            speed_lag: frames the speed term measures the change over (``speed_error``).
            state: start state (default: ``init_state``).
            genre: (B,) genre labels for the auxiliary genre head (``genres`` > 0).
            genre_weight: weight of its cross-entropy.
            final_state: a list that the state after the chunk's last frame is appended to
                (training that carries a stream on from chunk to chunk, ``train.carry_chunks``).
            labels: (B, T) long, a piece model's labels of ``targets`` and ``mask`` where the
                caller has them already (``piece_labels``' own, as ``chunk_labels`` cuts them
                from a whole sequence's); None: ``piece_labels`` finds them.

        Returns:
            (output (B, T, P), loss or None). The loss is MSEM of the poses (with a mixture
            head: the negative log-likelihood per known channel) plus the weighted velocity,
            speed and genre terms. A mixture model's output is its own sampled poses. A piece
            model's loss is the cross-entropy of the piece to start at each frame
            (``piece_labels``; no pose terms), and its output the pieces it dances.
        """
        B, T, _ = features.shape
        st = self.init_state(B) if state is None else state
        if targets is not None and teacher is None:
            teacher = torch.ones(T, dtype=torch.bool)
        K, Q = self.config.mixtures, self.config.pieces
        if labels is None and Q and targets is not None:
            labels = self.piece_labels(targets, mask)
        piece_ce, piece_n = features.new_zeros(()), features.new_zeros(())
        outs: list[Tensor] = []
        nll, count = features.new_zeros(()), features.new_zeros(())
        genre_loss = features.new_zeros(())
        for t in range(T):
            prev = st["prev"]  # (B, P): own output of t-1
            if targets is not None and t > 0 and bool(teacher[t]):
                truth = targets[:, t - 1]
                prev = truth if mask is None else torch.where(mask[:, t - 1], truth, prev)
            if noise > 0 and self.training:
                prev = prev + noise * torch.randn_like(prev)
            old = st
            y, st = self._step(features[:, t], prev, st)
            if K:
                logw, mu, ls = self.mixture(y, prev)
                if targets is not None:
                    a, n = self.mixture_nll(
                        logw, mu, ls, targets[:, t], None if mask is None else mask[:, t]
                    )
                    nll, count = nll + a.sum(), count + n.sum()
                y = self.mixture_sample(logw, mu, ls)
                st["prev"] = y
            if Q:
                if labels is not None:
                    lab = labels[:, t]
                    piece_ce = piece_ce + F.cross_entropy(y, lab, ignore_index=-1, reduction="sum")
                    piece_n = piece_n + (lab >= 0).sum()
                y = self._play(y, prev, old, st)
            if genre is not None and "genre_logits" in st:
                genre_loss = genre_loss + F.cross_entropy(st.pop("genre_logits"), genre)
            outs.append(y)
        if final_state is not None:
            final_state.append(st)
        out = torch.stack(outs, dim=1)  # (B, T, P)
        if targets is None:
            return out, None
        if Q:  # a piece head learns its pieces: cross-entropy per labelled frame
            loss = piece_ce / piece_n.clamp(min=1.0)
        else:
            loss = nll / count.clamp(min=1.0) if K else masked_mse(out, targets, mask)
        if velocity_weight > 0 and T > 1:
            vmask = None if mask is None else mask[:, 1:] & mask[:, :-1]
            dv = masked_mse(out[:, 1:] - out[:, :-1], targets[:, 1:] - targets[:, :-1], vmask)
            loss = loss + velocity_weight * dv
        if speed_weight > 0 and T > speed_lag:
            loss = loss + speed_weight * speed_error(out, targets, mask, speed_lag)
        if genre is not None and genre_weight > 0:
            loss = loss + genre_weight * genre_loss / T
        return out, loss

    @torch.no_grad()
    def run_free(self, features: Tensor, noise: float = 0.0) -> State:
        """The state after dancing ``features`` (B, T, F + C) freely from a fresh stream, with
        Gaussian noise of std ``noise`` on every fed-back pose (as generation feeds it back): the
        start of a training chunk that follows the network's own rollout (``train.burn_in``)."""
        st = self.init_state(features.shape[0])
        for t in range(features.shape[1]):
            prev = st["prev"]
            if noise > 0:
                prev = prev + noise * torch.randn_like(prev)
            old = st
            y, st = self._step(features[:, t], prev, st)
            st.pop("genre_logits", None)
            if self.config.mixtures:
                st["prev"] = self.mixture_sample(*self.mixture(y, prev))
            if self.config.pieces:
                self._play(y, prev, old, st)
        return st

    # ---- inference ---------------------------------------------------------------------

    @torch.inference_mode()
    def step(
        self,
        feature_frame: Tensor,
        state: State,
        *,
        temperature: float = 1.0,
        draws: tuple[float, np.ndarray] | None = None,
    ) -> tuple[Tensor, State]:
        """One frame: features (F + C,) or (B, F + C) -> pose (P,) or (B, P), new state.

        A mixture model samples its pose: with ``draws`` (one stream only: the uniform and the
        P normals of ``sampling.Draws.next``) exactly as the compiled step does, else from
        torch's generator. ``temperature`` scales the spread (0: the likeliest mean).
        """
        single = feature_frame.dim() == 1
        music = feature_frame.unsqueeze(0) if single else feature_frame
        prev, old = state["prev"], state
        genre_p = self._genre_p(music) if self.config.genre_input else None
        y, state = self._step(music, prev, state, genre_p)
        if self.config.pieces:
            u = draws[0] if draws is not None else None
            if self.config.piece_pace_genre:
                state["genre_avg"] = self._genre_avg(old["genre_avg"], genre_p)
            if bool((old["piece_at"] == 0).any()):  # a draw: the priors (live only) on the logits
                y = self._priors(y, music, genre_p, old, state)
            y = self._play(y, prev, old, state, temperature, u, live=True)
            if self.config.piece_pace:
                state["pace"] = self._pace(old["pace"], state["piece_vel"], state["prev"])
            if self.config.piece_genre_hold:
                state["genre_lean"] = self._lean(old["genre_lean"], state["piece"])
        if self.config.feedback_noise and temperature > 0:
            z = torch.from_numpy(draws[1].astype(np.float32)) if draws is not None else None
            z = torch.randn_like(y) if z is None else z.expand_as(y)
            state["prev"] = y + (temperature * self.config.feedback_noise) * z
        if self.config.mixtures:
            if draws is not None:
                u, z = draws
                P = self.config.pose_dim
                base = prev[0].numpy() if self.config.mixture_change else np.zeros(P, np.float32)
                p = sample_mixture(y[0].numpy(), base, self.config.mixtures, temperature, u, z)
                y = torch.from_numpy(p)[None]
            else:
                y = self.mixture_sample(*self.mixture(y, prev), temperature=temperature)
            state["prev"] = y
        return (y[0] if single else y), state

    @torch.inference_mode()
    def generate(self, features: Tensor, state: State | None = None) -> Tensor:
        """Free generation: features (T, F) or (B, T, F) -> poses (T, P) or (B, T, P)."""
        single = features.dim() == 2
        x = features.unsqueeze(0) if single else features
        out, _ = self.forward(x, None, state=state)
        return out[0] if single else out


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


__all__ = [
    "ARCHS",
    "DanceModel",
    "ModelConfig",
    "State",
    "count_parameters",
    "masked_mse",
    "speed_error",
]
