"""Model checkpoints (weights plus everything needed to use them) and the ``Dancer`` built on one.

A checkpoint is a plain dict of tensors and Python values, so it loads with
``torch.load(weights_only=True)``:

- ``format``/``version``: identify the file;
- ``arch``, ``model_args``: ``ModelConfig(**model_args)`` rebuilds the network;
- ``state_dict``: the weights;
- ``skeleton``: ``Skeleton.to_dict()`` of the poses it emits;
- ``feature_config``, ``feature_names``: the music features it reads;
- ``pose_channels``: what the output channels are: joint coordinates (for dwm23 in the
  dancer's own facing frame), then ``ROOT_CHANNELS`` for skeletons with a root trajectory
  (see ``encode_poses`` / ``decode_channels``);
- ``norm``: train-split mean/std of the features and of the pose channels;
- ``training``: data summary, split, settings, epochs, time; ``metrics``: losses and figures;
- ``rig`` (3D skeletons with a root, optional): the training split's bone lengths, which the
  ``Dancer`` holds every generated bone to (``livedance.rig``).

Two readers give the same arrays (tested): ``torch.load`` (``reader="torch"``, training and
evaluation) and ``livedance.model.torchzip`` (``reader="numpy"``, what ``load_dancer`` uses), which
needs no torch, so that ``live`` starts without importing it (a file holding a type that reader
does not know goes to ``torch.load``'s safe loader instead). A checkpoint read without torch
builds its ``DanceModel`` only when ``Checkpoint.model`` is asked for.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from livedance.atomic import atomic_path
from livedance.errors import CheckpointError, ConfigError, LivedanceError
from livedance.features import FeatureConfig
from livedance.model import DEFAULT_MODEL
from livedance.model.config import ModelConfig
from livedance.model.poses import pose_channel_names
from livedance.model.rig import Rig
from livedance.skeleton import Skeleton, get_skeleton

if TYPE_CHECKING:
    import torch

    from livedance.model.network import DanceModel

FORMAT = "livedance-checkpoint"


VERSION = 1


@dataclass
class Normalisation:
    """Per-channel mean and std of features (F,) and pose channels (P,), float32."""

    feature_mean: np.ndarray
    feature_std: np.ndarray
    pose_mean: np.ndarray
    pose_std: np.ndarray

    def features(self, raw: np.ndarray) -> np.ndarray:
        """Raw features (..., F) standardised as the training songs' were, float32: what
        training, the music genre estimator's fit and the studies read."""
        return ((raw - self.feature_mean) / self.feature_std).astype(np.float32)

    def to_dict(self) -> dict[str, torch.Tensor]:
        import torch

        return {k: torch.from_numpy(np.asarray(v, np.float32)) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict) -> Normalisation:
        return cls(**{k: np.asarray(d[k], dtype=np.float32) for k in cls.__dataclass_fields__})


@dataclass
class Checkpoint:
    """A loaded checkpoint: the model's configuration and weights, and its metadata.

    ``weights`` is the state dict as numpy arrays; ``model`` the ``DanceModel`` (eval mode),
    built from them (importing torch) the first time it is asked for when the file was read
    without torch.
    """

    config: ModelConfig
    weights: dict[str, np.ndarray]
    skeleton: Skeleton
    feature_config: FeatureConfig
    norm: Normalisation
    training: dict
    metrics: dict
    path: Path | None = None
    rig: Rig | None = None
    _model: DanceModel | None = field(default=None, repr=False, compare=False)

    @property
    def arch(self) -> str:
        return self.config.arch

    @property
    def model(self) -> DanceModel:
        if self._model is None:
            self._model = _build_model(self.config, self.weights, self.path)
        return self._model


def _build_model(cfg: ModelConfig, weights: dict, path: Path | None) -> DanceModel:
    """The ``DanceModel`` of ``cfg`` with ``weights`` (tensors or arrays), in eval mode."""
    import torch

    from livedance.model.network import DanceModel

    model = DanceModel(cfg)
    state = {k: torch.as_tensor(v) for k, v in weights.items()}
    try:
        model.load_state_dict(state)
    except (RuntimeError, TypeError) as err:
        first = str(err).strip().splitlines()[0]
        raise CheckpointError(f"{path}: weights do not fit the model ({first})") from None
    return model.eval()


def _check_weights(cfg: ModelConfig, weights: dict, path: Path) -> None:
    """Without torch: the weights a recurrent model needs, with their shapes, and no others."""
    from livedance.model.faststep import weight_shapes

    want = weight_shapes(cfg)
    missing = [k for k in want if k not in weights]
    unexpected = [k for k in weights if k not in want]
    wrong = [k for k in want if k in weights and tuple(np.shape(weights[k])) != want[k]]
    if missing or unexpected or wrong:
        what = (f"missing {', '.join(missing[:3])}" if missing else
                f"unexpected {', '.join(unexpected[:3])}" if unexpected else
                f"wrong shape of {', '.join(wrong[:3])}")  # fmt: skip
        raise CheckpointError(f"{path}: weights do not fit the model ({what})")


def plain(obj: object) -> object:
    """``obj`` with numpy values, paths and tuples made into types ``weights_only`` loads."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    import torch

    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (str, os.PathLike)):
        return str(obj)  # also turns str subclasses (torch.__version__) into plain str
    if obj is None or isinstance(obj, (bool, int, float, str, torch.Tensor)):
        return obj
    raise TypeError(f"cannot store a {type(obj).__name__} in a checkpoint")


def save_checkpoint(
    path: str | os.PathLike,
    model: DanceModel,
    *,
    skeleton: Skeleton,
    feature_config: FeatureConfig,
    norm: Normalisation,
    training: dict | None = None,
    metrics: dict | None = None,
    rig: Rig | None = None,
) -> Path:
    """Write a checkpoint atomically; returns the path."""
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "arch": model.config.arch,
        "model_args": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "skeleton": skeleton.to_dict(),
        "feature_config": feature_config.to_dict(),
        "feature_names": list(feature_config.names),
        "pose_channels": pose_channel_names(skeleton),
        "norm": norm.to_dict(),
        "training": plain(training or {}),
        "metrics": plain(metrics or {}),
    }
    if rig is not None:
        ckpt["rig"] = rig.to_dict()
    path = Path(path)
    import torch

    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)
    return path


def _torch_load(path: Path) -> dict:
    import torch

    # Older checkpoints hold torch.__version__ itself (a TorchVersion) in their training
    # record; it is a str subclass and safe to read.
    with torch.serialization.safe_globals([torch.torch_version.TorchVersion]):
        return torch.load(path, map_location="cpu", weights_only=True)


def _read(path: Path, reader: str = "torch") -> dict:
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    if reader not in ("torch", "numpy"):
        raise ValueError(f"reader must be 'torch' or 'numpy', not {reader!r}")
    try:
        if reader == "numpy":
            from livedance.model import torchzip

            try:
                ckpt = torchzip.load(path)
            except torchzip.RefusedGlobal:  # a type this reader does not know: torch's safe
                ckpt = _torch_load(path)  # loader decides (and refuses what it does not allow)
        else:
            ckpt = _torch_load(path)
    except (
        RuntimeError,
        pickle.UnpicklingError,
        zipfile.BadZipFile,
        EOFError,
        ValueError,
        OSError,
        AttributeError,
        ImportError,
        IndexError,
        KeyError,
        TypeError,
        UnicodeDecodeError,
    ) as err:
        raise CheckpointError(
            f"{path} is not a livedance checkpoint or is truncated ({type(err).__name__})"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a livedance checkpoint")
    if ckpt.get("version") != VERSION:
        raise CheckpointError(
            f"{path} has checkpoint version {ckpt.get('version')}; this livedance reads {VERSION}"
        )
    return ckpt


def load_checkpoint(
    path: str | os.PathLike = DEFAULT_MODEL,
    *,
    skeleton: str | None = None,
    feature_config: FeatureConfig | None = None,
    reader: str = "torch",
) -> Checkpoint:
    """Load and check a checkpoint.

    Args:
        path: the ``.pt`` file.
        skeleton: if given, the skeleton name the caller needs.
        feature_config: if given, the feature settings the caller will feed.
        reader: ``"torch"`` (``torch.load``; the model is built at once) or ``"numpy"`` (no
            torch: ``livedance.model.torchzip``; the weights of a recurrent model are checked
            against its configuration, the model is built when first asked for).

    Raises:
        CheckpointError: missing, truncated or foreign file; another skeleton or feature layout
            than asked for or than this version of livedance defines; weights that do not fit.
    """
    path = Path(path)
    ckpt = _read(path, reader)
    try:
        sk_info = ckpt["skeleton"]
        try:
            sk = get_skeleton(sk_info["name"])
        except LivedanceError as err:
            raise CheckpointError(f"{path}: {err}") from None
        if list(sk.joint_names) != list(sk_info["joint_names"]) or sk.dim != sk_info["dim"]:
            raise CheckpointError(
                f"{path} was trained for a different {sk.name} joint layout than this livedance"
            )
        if skeleton is not None and skeleton != sk.name:
            raise CheckpointError(f"{path} is a {sk.name} model, not {skeleton}")
        try:
            fc = FeatureConfig.from_dict(ckpt["feature_config"])
        except (ConfigError, TypeError, ValueError) as err:
            raise CheckpointError(f"{path} has unusable feature settings: {err}") from None
        if list(fc.names) != list(ckpt["feature_names"]):
            raise CheckpointError(
                f"{path} was trained on a feature layout this livedance does not produce"
            )
        if feature_config is not None and feature_config != fc:
            raise CheckpointError(
                f"{path} expects other feature settings than given: {fc.to_dict()}"
            )
        if ckpt["pose_channels"] != pose_channel_names(sk):
            raise CheckpointError(f"{path} has a pose channel layout this livedance cannot read")
        try:
            cfg = ModelConfig(**ckpt["model_args"])
        except (TypeError, ValueError) as err:
            raise CheckpointError(f"{path} has unusable model arguments: {err}") from None
        if cfg.n_features != fc.dim or cfg.pose_dim != len(ckpt["pose_channels"]):
            raise CheckpointError(f"{path}: model sizes do not match its features and skeleton")
        weights = ckpt["state_dict"]
        if not isinstance(weights, dict):
            raise CheckpointError(f"{path}: weights do not fit the model (no state dict)")
        model = None
        from livedance.model.faststep import FAST_ARCHS

        if reader == "torch" or cfg.arch not in FAST_ARCHS:
            model = _build_model(cfg, weights, path)  # checks the weights against the model
        else:
            _check_weights(cfg, weights, path)
        weights = {k: np.asarray(v) for k, v in weights.items()}  # views of the tensors' memory
        bad = [k for k, v in weights.items() if not np.isfinite(v).all()]
        if bad:
            raise CheckpointError(
                f"checkpoint {path} holds non-finite weights (NaN or inf in {', '.join(bad[:3])}"
                f"{' ...' if len(bad) > 3 else ''}); it cannot dance"
            )
        norm = Normalisation.from_dict(ckpt["norm"])
        if norm.feature_mean.shape != (fc.dim,) or norm.pose_mean.shape != (cfg.pose_dim,):
            raise CheckpointError(f"{path}: normalisation statistics have the wrong size")
        stats = (norm.feature_mean, norm.feature_std, norm.pose_mean, norm.pose_std)
        if not all(np.isfinite(a).all() for a in stats) or (norm.feature_std <= 0).any():
            raise CheckpointError(
                f"checkpoint {path} holds non-finite or zero normalisation statistics"
            )
        rig = None
        if ckpt.get("rig") is not None:
            try:
                rig = Rig.from_dict(ckpt["rig"], sk)
            except CheckpointError as err:
                raise CheckpointError(f"{path}: {err}") from None
    except KeyError as err:
        raise CheckpointError(f"{path} lacks the entry {err.args[0]!r}") from None
    return Checkpoint(
        cfg, weights, sk, fc, norm, ckpt.get("training", {}), ckpt.get("metrics", {}), path, rig,
        _model=model,
    )  # fmt: skip
