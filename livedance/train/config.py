"""Training configuration files (TOML): ``[model]`` and ``[train]`` tables, validated.

A config file looks like ``configs/lstm-sa.toml``::

    [model]
    arch = "lstm-sa"
    lookback = 15

    [train]
    epochs = 30
    lr = 0.001

Unknown tables or keys and values of the wrong type are ``ConfigError``s naming the key.
``n_features`` and ``pose_dim`` are not settable: they follow from the data.
"""

from __future__ import annotations

import dataclasses
import math
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser as the tomli package
    import tomli as tomllib  # type: ignore[no-redef]

from livedance.errors import ConfigError
from livedance.model.network import ModelConfig
from livedance.model.sampling import CONTEXT_WARMUP

DATA_DERIVED = ("n_features", "pose_dim")
# the weights of the terms on the generated poses (a piece head, which learns by cross-entropy
# alone, needs them all at 0: livedance.train.loop)
POSE_TERM_WEIGHTS: tuple[str, ...] = (
    "velocity_weight",
    "speed_weight",
    "bone_weight",
    "rhythm_weight",
    "accel_weight",
    "band_weight",
    "envelope_weight",
    "style_weight",
    "floor_weight",
)


@dataclass
class TrainConfig:
    """Training settings (the ``[train]`` table)."""

    epochs: int = 30  # most epochs; early stopping usually ends sooner
    batch_size: int = 32  # chunks per optimiser step
    chunk: int = 50  # frames per unrolled chunk (2 s at 25 fps)
    chunks_per_epoch: int = 0  # chunks per epoch; 0: one chunk per `chunk` train frames
    lr: float = 0.001  # Adam learning rate (paper)
    teacher_frames: int = 5  # auto-conditioning: ground-truth frames fed back in a row ...
    free_frames: int = 10  # ... then this many frames of the model's own output
    free_frames_end: int = 0  # rollout schedule: free frames grow to this (0: no growth) ...
    chunk_end: int = 0  # ... and the chunk to this many frames (0: ``chunk`` throughout) ...
    grow_epochs: int = 0  # ... linearly over this many epochs after the warm-up
    burn_in: int = 0  # frames the network dances freely (no gradient) before each chunk
    ground_data: bool = False  # the songs' root height is taken above their own floor (the run
    #   paths' Grounder) before training: the capture's floor wanders 4-45 cm from song to song,
    #   which a piece head would carry into its joins between pieces of different songs
    carry_chunks: int = 0  # each batch row dances this many consecutive chunks of one song,
    #   its state carried on (detached) from chunk to chunk; 0: every chunk from a fresh state
    warmup_epochs: int = 2  # epochs of pure teacher forcing before auto-conditioning starts
    noise: float = 0.05  # std of Gaussian noise on the fed-back pose (normalised units)
    velocity_weight: float = 1.0  # weight of the frame-difference (velocity) MSEM term
    speed_weight: float = 1.0  # weight of the per-chunk mean-speed term (against freezing)
    speed_lag: int = 1  # frames that term measures the change over (2+: a zigzag is no speed)
    bone_weight: float = 0.0  # weight of the relative bone-length error term
    rhythm_weight: float = 0.0  # weight of the joint-speed autocorrelation term (the metre)
    rhythm_lag: int = 48  # most frames of lag of that autocorrelation
    accel_weight: float = 0.0  # weight of the per-chunk mean-acceleration term (against jitter)
    band_weight: float = 0.0  # weight of the velocity-amplitude-per-frequency-band term
    envelope_weight: float = 0.0  # weight of the band term on the mean joint speed's swell
    floor_weight: float = 0.0  # weight of the lowest foot's vertical change beyond 1 cm a frame
    style_weight: float = 0.0  # weight of the genre critic's cross-entropy (``StyleCritic``)
    genre_balance: float = 0.0  # chunks per genre: 0 by frames, 1 every genre equally often
    genre_weight: float = 0.0  # weight of the auxiliary genre head's cross-entropy
    # with model.genre_input: the music genre estimator is also fit on the songs of every genre
    # but the commonest, played this many times as fast (``train.augment``: tempo-stretched
    # features; the network trains on the songs as they are); []: on the training songs alone
    genre_stretch: list[float] = field(default_factory=list)
    # with genre_stretch: the songs of the commonest genre (the waltz) are stretched too, and
    # their fresh starts' copies (genre_fresh_starts), so that the estimator also hears a waltz
    # played faster or slower as a waltz; off: the commonest genre's songs are heard at many
    # tempi already (stop 25's form; models/README.md "A waltz at any tempo (stop 41)")
    genre_stretch_all: bool = False
    # with model.genre_input: the music genre estimator's balanced fit leans back towards how
    # common each genre is among the training songs by this much (its bias plus this times the
    # log of each genre's share of the songs: 0 balanced, 1 the data's base rate)
    genre_prior: float = 0.0
    # with model.genre_input: the music genre estimator is fit without the music's level (its
    # weights on the context's means of log_rms and mfcc_0 are 0), so that the level a song is
    # recorded or heard at does not name its genre (``train.augment``)
    genre_level_free: bool = False
    # with model.genre_input: the music genre estimator is fit on each song's frames from this
    # one on (the context's averages warm up over the frames before it; 250: from 10 s in, as
    # the estimators before stop 31 were), so that it also hears a stream's first seconds
    genre_fit_from: int = CONTEXT_WARMUP
    # with model.genre_input: the music genre estimator is also fit on streams started fresh
    # every this many seconds into each training song (a live session's first seconds: the
    # features through the live extractor started there, ``train.augment.fresh_starts``, with
    # the copies of genre_stretch for the rarer genres); 0: off
    genre_fresh_starts: float = 0.0
    # each training chunk's music is heard up to this many dB louder or quieter (uniform, a
    # level per chunk: ``train.augment.level_offsets``), so that the network dances the same to
    # a song at any level; 0: as recorded
    level_db: float = 0.0
    grad_clip: float = 1.0  # max gradient norm
    patience: int = 5  # early stopping: epochs without a better validation loss
    val_fraction: float = 0.15  # share of sequences held out for validation
    test_fraction: float = 0.15  # share of sequences held out for testing
    split_seed: int = 0  # seed of the sequence split
    seed: int = 0  # seed of initialisation, sampling and noise
    max_minutes: float = 0.0  # stop after this many minutes of training (0: no limit)
    threads: int = (
        1  # torch CPU threads for training (2 threads ran 8x slower on a busy 2-core box)
    )

    def __post_init__(self) -> None:
        positive = (
            "epochs",
            "batch_size",
            "chunk",
            "teacher_frames",
            "patience",
            "threads",
            "rhythm_lag",
            "speed_lag",
        )
        for name in positive:
            if getattr(self, name) < 1:
                raise ConfigError(f"train.{name} must be at least 1, not {getattr(self, name)}")
        for name in (
            "chunks_per_epoch",
            "free_frames",
            "warmup_epochs",
            "free_frames_end",
            "chunk_end",
            "grow_epochs",
            "burn_in",
            "carry_chunks",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"train.{name} must not be negative")
        for name in ("lr", "grad_clip"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"train.{name} must be positive, not {getattr(self, name)}")
        for name in ("noise", *POSE_TERM_WEIGHTS, "max_minutes", "genre_balance", "genre_weight"):
            if getattr(self, name) < 0:
                raise ConfigError(f"train.{name} must not be negative")
        if not (
            0 <= self.val_fraction < 1
            and 0 <= self.test_fraction < 1
            and self.val_fraction + self.test_fraction < 1
        ):
            raise ConfigError(
                "train.val_fraction and train.test_fraction must be in [0, 1) and sum below 1"
            )

        try:
            stretch = [float(x) for x in self.genre_stretch]
        except (TypeError, ValueError):
            stretch = [math.nan]
        if not all(math.isfinite(x) and x > 0 for x in stretch):
            raise ConfigError(
                f"train.genre_stretch must be a list of positive numbers, not {self.genre_stretch!r}"
            )
        self.genre_stretch = stretch
        if self.genre_stretch_all and not stretch:
            raise ConfigError("train.genre_stretch_all needs train.genre_stretch (the tempi)")
        if not (math.isfinite(self.genre_prior) and 0.0 <= self.genre_prior <= 1.0):
            raise ConfigError(f"train.genre_prior must be in 0..1, not {self.genre_prior}")
        if not 1 <= self.genre_fit_from <= 10 * CONTEXT_WARMUP:
            raise ConfigError(
                f"train.genre_fit_from must be 1..{10 * CONTEXT_WARMUP} frames, "
                f"not {self.genre_fit_from}"
            )
        if not (math.isfinite(self.genre_fresh_starts) and self.genre_fresh_starts >= 0.0):
            raise ConfigError(
                f"train.genre_fresh_starts must be 0 (off) or more seconds, "
                f"not {self.genre_fresh_starts}"
            )
        if 0.0 < self.genre_fresh_starts < 1.0:
            raise ConfigError(
                f"train.genre_fresh_starts must be at least 1 s apart, not {self.genre_fresh_starts}"
            )
        if not (math.isfinite(self.level_db) and 0.0 <= self.level_db <= 60.0):
            raise ConfigError(f"train.level_db must be in 0..60 dB, not {self.level_db}")
        if self.level_db and self.carry_chunks:
            raise ConfigError("train.level_db and train.carry_chunks cannot be used together")
        if self.carry_chunks and self.burn_in:
            raise ConfigError("train.carry_chunks and train.burn_in cannot be used together")
        if self.carry_chunks and (self.grow_epochs or self.chunk_end):
            raise ConfigError("train.carry_chunks needs a fixed chunk (no rollout schedule)")
        if self.chunk_end and self.chunk_end < self.chunk:
            raise ConfigError(
                f"train.chunk_end ({self.chunk_end}) is below train.chunk ({self.chunk})"
            )

    def schedule(self, epoch: int) -> tuple[int, int]:
        """(chunk, free_frames) of ``epoch`` (1-based): the rollout schedule grows both linearly
        from their start values over ``grow_epochs`` epochs after the warm-up."""
        if not self.grow_epochs:
            return self.chunk, self.free_frames
        x = min(max(epoch - self.warmup_epochs, 0) / self.grow_epochs, 1.0)
        chunk = self.chunk + round(x * (max(self.chunk_end, self.chunk) - self.chunk))
        free_end = self.free_frames_end or self.free_frames
        return chunk, self.free_frames + round(x * (free_end - self.free_frames))

    def final_schedule(self) -> tuple[int, int]:
        """(chunk, free_frames) once the rollout schedule has grown (validation's pattern)."""
        return self.schedule(self.warmup_epochs + self.grow_epochs + 1)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class RunConfig:
    """A whole config file: model arguments (without the data-derived sizes) and training."""

    model: dict = field(default_factory=dict)
    train: TrainConfig = field(default_factory=TrainConfig)

    def model_config(self, n_features: int, pose_dim: int, arch: str | None = None) -> ModelConfig:
        """The ModelConfig for data of these sizes; ``arch`` overrides the file's."""
        args = dict(self.model)
        if arch is not None:
            args["arch"] = arch
        try:
            return ModelConfig(**args, n_features=n_features, pose_dim=pose_dim)
        except ValueError as err:
            raise ConfigError(f"model: {err}") from None


def _type_ok(value: object, hint: object) -> bool:
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    return True


def _check_table(table: dict, cls: type, where: str, skip: tuple[str, ...] = ()) -> dict:
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls) if f.name not in skip]
    out = {}
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(known)})")
        hint = hints[key]
        if not _type_ok(value, hint):
            name = getattr(hint, "__name__", str(hint))
            raise ConfigError(
                f"{where}: {key} must be of type {name}, not {type(value).__name__} ({value!r})"
            )
        if hint is float and not math.isfinite(value):
            raise ConfigError(f"{where}: {key} must be a finite number, not {value!r}")
        out[key] = float(value) if hint is float else value
    return out


def parse_config(data: dict, source: str = "config") -> RunConfig:
    """Validate a parsed TOML document into a RunConfig."""
    for key in data:
        if key not in ("model", "train"):
            raise ConfigError(f"{source}: unknown table [{key}] (known: [model], [train])")
        if not isinstance(data[key], dict):
            raise ConfigError(f"{source}: {key} must be a table")
    model = _check_table(data.get("model", {}), ModelConfig, f"{source} [model]", DATA_DERIVED)
    train_args = _check_table(data.get("train", {}), TrainConfig, f"{source} [train]")
    try:
        ModelConfig(**model)
    except ValueError as err:
        raise ConfigError(f"{source} [model]: {err}") from None
    try:
        train = TrainConfig(**train_args)
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from None
    return RunConfig(model=model, train=train)


def load_config(path: str | os.PathLike) -> RunConfig:
    """Read and validate a TOML config file."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read config file {path}: {err}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path} is not valid TOML: {err}") from None
    return parse_config(data, str(path))
