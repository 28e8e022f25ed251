"""``ModelConfig``: the constructor arguments of a dance model, kept apart from the network.

Torch-free, so that a checkpoint can be read and run (``load_dancer``, the compiled step) without
importing torch; ``livedance.model.network`` builds the PyTorch modules from it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from livedance.model.sampling import CONTEXT_CHANNELS

ARCHS: tuple[str, ...] = ("lstm-sa", "lstm", "am", "sa", "cnn")
MIN_GAIN, MAX_GAIN = 0.8, 1.25  # the values ``ModelConfig.tempo_gain`` may take


def _draw(default: float, *, prior: bool = False):
    """A setting that acts at a draw of the live step only, never in training, so that a trained
    checkpoint can take another value (``DRAW_SETTINGS``, models/draw_settings.py)."""
    return field(default=default, metadata={"draw": True, "prior": prior})


def _prior(default: float):
    """A draw setting (``_draw``) that turns a prior on the draw on (> 0): its tables exist only
    in a checkpoint trained with it on, so a checkpoint's value can change but not turn it on or
    off (``DRAW_PRIORS``)."""
    return _draw(default, prior=True)


@dataclass
class ModelConfig:
    """Constructor arguments of a dance model; stored in checkpoints as a plain dict."""

    arch: str = "lstm-sa"  # one of ARCHS
    n_features: int = 28  # music feature vector length (FeatureConfig().dim)
    pose_dim: int = 73  # output channels: J*D joint coordinates (+4 root channels for dwm23)
    hidden: int = 128  # units per LSTM layer and width of the attention (paper: 128)
    enc_layers: int = 3  # encoder LSTM layers (paper: 3)
    dec_layers: int = 3  # decoder LSTM layers (paper: 3)
    lookback: int = 15  # past frames the attention / convolution window covers (paper: 15)
    sa_blocks: int = 2  # self-attention blocks of the `sa` baseline
    cnn_layers: int = 3  # temporal convolution layers of the `cnn` baseline
    kernel: int = 5  # temporal convolution width of the `cnn` baseline
    dropout: float = 0.0  # dropout on the decoder input during training
    residual: bool = False  # emit fed-back pose + a learned change (Martinez et al. 2017)
    pose_to_decoder: bool = True  # LSTM archs: the decoder also reads the fed-back pose
    mixtures: int = 0  # LSTM archs, > 0: a mixture density head of this many diagonal Gaussians
    #   over the change from the fed-back pose, sampled (livedance.model.sampling); 0: dense head
    mixture_change: bool = False  # the mixture's means are changes from the fed-back pose
    #   (True) or poses (False; True drifted off in free generation, see models/README.md)
    feedback_noise: float = 0.0  # dense head, > 0: sampling by Gaussian noise of this std
    #   (times the temperature) on the fed-back pose, as in training; the output stays clean
    draw_smoothing: float = 0.0  # sampling: AR(1) coefficient of the draws across frames
    #   (0: fresh every frame; near 1: the deviations from the means change slowly)
    context: int = 0  # > 0: a slow music context (autocorrelation at this many lags of log RMS
    #   and onset strength, livedance.model.sampling) is an extra input; 0: none
    context_means: bool = False  # the context also carries every feature's weighted mean
    context_window: int = 0  # > 0: the context's summaries are over the last this many frames,
    #   each weighing the same (more than the longest lag, 2 * context); 0: exponentially
    #   weighted over sampling.CONTEXT_TAU frames
    context_stds: bool = False  # with context_window and context_means: every feature's
    #   spread over the window too, after its mean
    genre_input: int = 0  # > 0 (with context): the model reads the probabilities of this many
    #   genres from a fixed linear estimator over the music context (fitted on the train songs)
    genre_to_decoder: bool = False  # with genre_input: the decoder reads the genre
    #   probabilities too, next to the attention context (and the fed-back pose)
    genres: int = 0  # > 0: an auxiliary genre head on the encoder (training only); 0: none
    pieces: int = 0  # LSTM archs, > 0: a categorical head over a codebook of this many real
    #   motion pieces (livedance.model.pieces), drawn and danced piece by piece; 0: dense head
    piece_length: int = 10  # frames per motion piece (with pieces)
    piece_members: int = 1  # with pieces: real windows kept per piece (cluster); a draw dances
    #   the one that starts nearest the fed-back pose (livedance.model.pieces)
    piece_velocity: float = 0.0  # with piece_members: the member chosen also matches the
    #   dance's last frame-to-frame change with its own first one, weighted by this; 0: the pose only
    piece_temperature: float = 1.0  # with pieces: the temperature the logits are drawn at when
    #   the user's is 1 (the two multiply), the model's own setting, chosen on validation songs
    piece_match: float = 0.0  # with pieces, > 0: at a draw, each piece's logit is lowered by
    #   this times the mean squared distance (normalised units) of its first frame from the
    #   fed-back pose on the joined channels (a continuity prior, as motion matching has); 0: none
    piece_fade: float = 0.0  # with pieces, > 0: the join offset fades exponentially with this
    #   time constant in frames, across pieces, and the root's step and turn (velocities) are
    #   not joined; 0: it fades out linearly within each piece, on every channel
    piece_genre: float = _prior(0.0)  # with pieces and genre_input, > 0: at a draw, each piece's
    #   logit is raised by this times how typical the piece is of the genre the music genre
    #   estimator names (log p(piece | genre) - log p(piece) on the training windows: the
    #   piece_genre buffer); in the live step only (step and the compiled step), not in training
    piece_song: float = _prior(0.0)  # with pieces and genre_input, > 0: at a draw, each piece's
    #   logit is also raised by this times how typical the piece is of the training song whose music
    #   sounds nearest (its mean normalised music context, the song_context buffer; the table is the
    #   piece_song buffer); in the live step only, as piece_genre
    piece_songs: int = 0  # with piece_song: how many training songs the prior knows (set by
    #   livedance train to the train split's songs; not written in a config)
    piece_pace: float = _prior(0.0)  # with pieces, > 0: a pace prior, against long runs of fast or
    #   slow pieces. The stream keeps its pace (pieces.pace_speed of each frame: the body's motion
    #   in the world) averaged over the last piece_pace_tau frames; where its log ratio to the mean
    #   pace of the training dances is beyond +-piece_pace_band, each piece's logit at a draw is
    #   lowered by this times the excess times the piece's centred log speed (the piece_speed
    #   buffer): slower pieces after a fast run, faster after a slow one. In the live step only, as
    #   piece_genre
    piece_next: float = _prior(0.0)  # with pieces, > 0: a transition prior. At a draw, each piece's
    #   logit is raised by this times how often it follows the piece being danced in the
    #   training dances (log p(next | piece) - log p(next) over windows a piece apart: the
    #   piece_next buffer), so that a stream goes on as the real dances go on. In the live step
    #   only, as piece_genre
    piece_pace_tau: float = _draw(50.0)  # frames: the time constant of the pace's average
    piece_pace_band: float = _draw(0.3)  # the log ratio of the pace to the data's it lets be
    piece_pace_genre: float = _prior(0.0)  # with piece_pace and genre_input, 0..1: the pace prior's
    #   reference moves towards the mean pace of the training dances of the genre that the music
    #   genre estimator has named over the last seconds (its probabilities averaged over
    #   piece_pace_genre_tau frames: a steady reading, not the frame's), where that genre is
    #   slower than the training dances on average, so that a waltz is held near a waltz's pace
    #   (a faster genre keeps the training dances' reference). The log reference is log pace_ref
    #   plus this times min(log pace_genre_ref[genre] - log pace_ref, 0): 1, the genre's pace
    #   (the pace_genre_ref buffer); 0, the training dances' (off). In the live step only, as
    #   piece_genre (pieces.pace_targets)
    piece_pace_genre_tau: float = _draw(250.0)  # frames: the time constant of that steady reading
    piece_genre_hold: float = _prior(0.0)  # with piece_genre: at a draw, this times how far the
    #   stream's lean towards the genre the music estimator names (the piece_genre table's value
    #   of the pieces danced, averaged over piece_genre_hold_tau frames) falls short of
    #   piece_genre_hold_share of the training dances' own (the genre_lean_ref buffer), times
    #   each piece's value for that genre: a dance that has drifted to another genre's pieces is
    #   pulled back harder, one dancing its genre's pieces is left to the genre prior alone. A
    #   fresh stream's lean is on target (no pull until it drifts). In the live step only, as
    #   piece_genre (pieces.genre_leans)
    piece_genre_hold_tau: float = _draw(100.0)  # frames: the time constant of the stream's lean
    piece_genre_hold_share: float = _draw(0.8)  # 0..1: the share of the training dances' lean
    #   held to
    piece_genre_ramp: float = _draw(0.0)  # with piece_genre and piece_pace_genre, > 0: the genre
    #   prior's weight grows as a stream hears the song: piece_genre_start + (piece_genre -
    #   piece_genre_start) s ** piece_genre_ramp, s the mass of the steady genre reading (1 -
    #   exp(-n / piece_pace_genre_tau) after n frames of a fresh stream, kept through a rest);
    #   0: piece_genre throughout (off). In the live step only, as piece_genre
    piece_genre_start: float = _draw(0.0)  # with piece_genre_ramp: the genre prior's weight at a
    #   stream's first frame
    piece_next_release: float = _draw(0.0)  # with piece_next, piece_genre and piece_pace_genre,
    #   0..1: the transition prior lets go of a piece of another genre. At a draw it is off where
    #   the piece being danced is most typical (its piece_genre row's largest) of another genre
    #   than the one the music estimator names, while the steady genre reading names that genre
    #   too and has filled to at least this much of its mass (0.8: 16 s into a stream; a fresh
    #   stream's reading is not yet steady), so that a stream that hears a new song's genre is
    #   not held in the old song's chains. 0: off. In the live step only, as piece_genre
    piece_phase: float = _prior(0.0)  # with pieces and piece_pace_genre, > 0: a phase prior that
    #   keeps the bar. Each codebook row is a real window of a training dance, and its bar phase
    #   there at its first and last frames (the dance's pace about its strongest repeat,
    #   pieces.piece_phases) is stored (the piece_phase buffer, set by training). At a draw each
    #   piece is lowered by this times how far its nearest member starts from where the row
    #   danced before ended (1 - cos of the phase difference), so that the next piece goes on in
    #   the bar, not back; while the steady genre reading names a genre whose dances have a clear
    #   bar (the phase_genres buffer, set by training: the waltz), not otherwise. Without it the
    #   generated waltzes go through their bar at 0.906x the real rate (models/README.md "The
    #   dance's tempo"). In the live step only, as piece_genre
    piece_phase_member: float = _draw(0.0)  # with piece_phase, >= 0: the member danced is chosen
    #   with that phase difference too, this times it beside the distance from the pose
    tempo_follow: float = _prior(0.0)  # with pieces and piece_pace_genre, > 0: the tempo clock
    #   (livedance.model.clock): the dance follows the music's tempo. Every 5 s the last 20 s of
    #   the onset strength are matched, on a logarithmic lag axis, against the training songs'
    #   of the genre the steady reading names (the tempo_template and tempo_genres buffers, set
    #   by training), and where three readings agree the model is stepped that many times a
    #   frame. In the live step only (Dancer.step and Dancer.run alike), as piece_genre
    tempo_gain: float = _draw(1.0)  # with tempo_follow, in MIN_GAIN..MAX_GAIN: while the steady
    #   reading names a genre the clock follows (the waltz), the model is stepped this many times
    #   the clock's rate, the music's tempo over the training songs': the model's own bar is
    #   slower than its training dancers' (at 1, 0.968x on the training waltzes: tempo_study.py's
    #   measurement 9, which prints the gain that makes it theirs). 1: off

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise ValueError(f"unknown arch {self.arch!r}: choose one of {', '.join(ARCHS)}")
        for name in ("n_features", "pose_dim", "hidden", "enc_layers", "dec_layers", "lookback"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1, not {getattr(self, name)}")
        if self.genre_input and not self.context:
            raise ValueError("genre_input needs a music context (context > 0)")
        if self.genre_to_decoder and not (
            self.genre_input and self.arch in ("lstm-sa", "lstm", "am")
        ):
            raise ValueError("genre_to_decoder needs genre_input and an LSTM decoder")
        for name in ("mixtures", "context", "context_window", "genres", "genre_input"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"{name} must not be negative, not {getattr(self, name)}")
        if self.context_window and not (self.context and self.context_window > 2 * self.context):
            raise ValueError(
                f"context_window ({self.context_window}) needs a music context and must exceed "
                f"its longest lag (2 * context = {2 * self.context})"
            )
        if self.context_stds and not (self.context_window and self.context_means):
            raise ValueError("context_stds needs context_window and context_means")
        if float(self.feedback_noise) < 0 or (self.feedback_noise and self.mixtures):
            raise ValueError("feedback_noise must be >= 0, and only for a dense head")
        if not 0.0 <= float(self.draw_smoothing) < 1.0:
            raise ValueError(f"draw_smoothing must be in [0, 1), not {self.draw_smoothing}")
        if self.mixtures and self.arch not in ("lstm-sa", "lstm", "am"):
            raise ValueError(f"a mixture head needs an LSTM arch, not {self.arch!r}")
        if (
            self.pieces < 0
            or self.piece_length < 1
            or self.piece_members < 1
            or self.piece_songs < 0
            or min(self.piece_fade, self.piece_match, self.piece_velocity) < 0
            or min(self.piece_genre, self.piece_song, self.piece_pace, self.piece_pace_band) < 0
            or self.piece_next < 0
            or not (self.piece_pace_tau >= 1)
            or not (0.0 <= self.piece_pace_genre <= 1.0)
            or not (self.piece_pace_genre_tau >= 1)
            or self.piece_genre_hold < 0
            or not (self.piece_genre_hold_tau >= 1)
            or not (0.0 <= self.piece_genre_hold_share <= 1.0)
            or min(self.piece_genre_ramp, self.piece_genre_start) < 0
            or min(self.piece_phase, self.piece_phase_member, self.tempo_follow) < 0
            or not (self.piece_temperature > 0)
        ):
            raise ValueError(
                "pieces, piece_fade, piece_match, piece_velocity, piece_genre, piece_song, "
                "piece_songs, piece_pace, piece_pace_band, piece_next, piece_genre_hold, "
                "piece_genre_ramp, piece_genre_start, piece_phase, piece_phase_member and tempo_follow "
                "must not be "
                "negative, piece_length, "
                "piece_pace_tau, piece_pace_genre_tau and "
                "piece_genre_hold_tau must be at least 1, piece_pace_genre and "
                "piece_genre_hold_share in 0..1, and piece_temperature above 0"
            )
        if self.pieces and (
            self.arch not in ("lstm-sa", "lstm", "am")
            or self.mixtures
            or self.feedback_noise
            or self.residual
        ):
            raise ValueError(
                "a piece head needs an LSTM arch, without mixtures, feedback_noise or residual"
            )
        if self.piece_genre and not (self.pieces and self.genre_input):
            raise ValueError("piece_genre needs a piece head (pieces) and genre_input")
        if self.piece_genre_ramp and not (self.piece_genre and self.piece_pace_genre):
            raise ValueError(
                "piece_genre_ramp needs piece_genre and piece_pace_genre (the steady genre reading)"
            )
        if self.piece_song and not (self.pieces and self.genre_input):
            raise ValueError("piece_song needs a piece head (pieces) and genre_input")
        if self.piece_pace and not self.pieces:
            raise ValueError("piece_pace needs a piece head (pieces)")
        if self.piece_pace_genre and not (self.piece_pace and self.genre_input):
            raise ValueError("piece_pace_genre needs the pace prior (piece_pace) and genre_input")
        if self.piece_genre_hold and not self.piece_genre:
            raise ValueError("piece_genre_hold needs the genre prior (piece_genre)")
        if self.piece_next and not self.pieces:
            raise ValueError("piece_next needs a piece head (pieces)")
        if not 0.0 <= self.piece_next_release <= 1.0:
            raise ValueError(f"piece_next_release must be in 0..1, not {self.piece_next_release}")
        if self.piece_next_release and not (
            self.piece_next and self.piece_genre and self.piece_pace_genre
        ):
            raise ValueError(
                "piece_next_release needs piece_next, piece_genre and piece_pace_genre (the steady "
                "genre reading)"
            )
        if self.piece_phase and not (self.pieces and self.piece_pace_genre):
            raise ValueError(
                "piece_phase needs a piece head (pieces) and the steady genre reading "
                "(piece_pace_genre)"
            )
        if self.piece_phase_member and not self.piece_phase:
            raise ValueError("piece_phase_member needs the phase prior (piece_phase)")
        if not MIN_GAIN <= self.tempo_gain <= MAX_GAIN:  # NaN too
            raise ValueError(
                f"tempo_gain must be from {MIN_GAIN:g} to {MAX_GAIN:g}, not {self.tempo_gain}"
            )
        if self.tempo_follow and not (self.pieces and self.piece_pace_genre):
            raise ValueError(
                "tempo_follow needs a piece head (pieces) and the steady genre reading "
                "(piece_pace_genre)"
            )
        if self.arch == "cnn" and self.lookback - self.cnn_layers * (self.kernel - 1) < 1:
            raise ValueError(
                f"lookback {self.lookback} is too short for {self.cnn_layers} convolutions "
                f"of width {self.kernel}"
            )

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def context_form(self) -> tuple[int, bool, int, bool]:
        """The music context's form, as ``sampling.music_context`` takes it after the features
        and channels: (context, context_means, context_window, context_stds)."""
        return (self.context, self.context_means, self.context_window, self.context_stds)

    @property
    def context_parts(self) -> dict[str, slice]:
        """Where each part of the music context lies among its columns (the layout of
        ``sampling.ContextState.update``): the autocorrelations of ``sampling.CONTEXT_CHANNELS``
        at every lag, channel by channel; with ``context_means`` every feature's mean; with a
        ``context_window`` and ``context_stds`` too, every feature's spread. A part that is off
        is an empty slice at the end."""
        lags = len(CONTEXT_CHANNELS) * self.context if self.context else 0
        means = lags + (self.n_features if self.context and self.context_means else 0)
        spread = self.context_window and self.context_stds and means > lags
        stds = means + (self.n_features if spread else 0)
        return {
            "autocorrelations": slice(0, lags),
            "means": slice(lags, means),
            "stds": slice(means, stds),
        }

    @property
    def context_dim(self) -> int:
        """Extra input channels of the music context: its parts' (``context_parts``)."""
        return self.context_parts["stds"].stop

    @property
    def head_dim(self) -> int:
        """Outputs of the head: the pose, the mixture's logits, mean changes and log stds, or
        the logits of the motion pieces."""
        K, P = self.mixtures, self.pose_dim
        if self.pieces:
            return self.pieces
        return K * (1 + 2 * P) if K else P


# the settings marked beside their fields above: every draw setting, and those that turn a prior on
DRAW_SETTINGS: tuple[str, ...] = tuple(
    f.name for f in fields(ModelConfig) if f.metadata.get("draw")
)
DRAW_PRIORS: tuple[str, ...] = tuple(f.name for f in fields(ModelConfig) if f.metadata.get("prior"))
