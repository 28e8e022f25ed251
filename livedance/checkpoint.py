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
"""

from __future__ import annotations

import os
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from livedance.atomic import atomic_path
from livedance.errors import CheckpointError, ConfigError, LivedanceError
from livedance.faststep import FastState, FastStep, fast_step_for
from livedance.features import FeatureConfig
from livedance.model import DanceModel, ModelConfig, State
from livedance.rig import Rig
from livedance.skeleton import Skeleton, get_skeleton

FORMAT = "livedance-checkpoint"
VERSION = 1
DEFAULT_MODEL: Path = Path(__file__).resolve().parent.parent / "models" / "lstm-sa-dwm23.pt"
ROOT_CHANNELS: tuple[str, ...] = ("root_dx", "root_y", "root_dz", "root_dyaw")
# Joint pairs whose left-right vectors give the dancer's facing (sum of both), per skeleton.
FACING_PAIRS: dict[str, tuple[tuple[str, str], ...]] = {
    "dwm23": (("hip_a", "hip_b"), ("shoulder_a", "shoulder_b")),
}


def pose_channel_names(skeleton: Skeleton) -> list[str]:
    """Names of the model's output channels for ``skeleton``: joints x axes, then the root."""
    axes = "xyz"[: skeleton.dim]
    names = [f"{j}.{a}" for j in skeleton.joint_names for a in axes]
    return names + (list(ROOT_CHANNELS) if skeleton.has_root else [])


def facing_yaw(poses: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Heading of the body about the vertical axis per frame, radians: (T, J, 3) -> (T,)."""
    idx = {n: i for i, n in enumerate(skeleton.joint_names)}
    v = sum(poses[:, idx[a]] - poses[:, idx[b]] for a, b in FACING_PAIRS[skeleton.name])
    return np.arctan2(v[:, 2], v[:, 0])


def rotate_y(xyz: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate points (T, ..., 3) about the vertical axis by ``yaw`` (T,): +x turns towards +z."""
    c = np.cos(yaw).reshape(-1, *([1] * (xyz.ndim - 2)))
    s = np.sin(yaw).reshape(c.shape)
    out = xyz.copy()
    out[..., 0] = xyz[..., 0] * c - xyz[..., 2] * s
    out[..., 2] = xyz[..., 0] * s + xyz[..., 2] * c
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def encode_poses(
    poses: np.ndarray, mask: np.ndarray, root: np.ndarray | None, skeleton: Skeleton
) -> tuple[np.ndarray, np.ndarray]:
    """Poses (T, J, D), mask (T, J), root (T, 3) | None -> channels (T, P), channel mask (T, P).

    For skeletons with a root (dwm23) every frame is turned into the dancer's own facing frame
    (hips and shoulders along +x), so the model learns body shapes, not the direction the
    dancer happens to face; the root becomes ``ROOT_CHANNELS``: horizontal displacement in that
    frame, height, and the change of heading. Frame 0's displacement and turn are unknown and
    masked. Undetected points are set to 0.
    """
    T = len(poses)
    poses = np.asarray(poses, dtype=np.float32)
    fmask = np.repeat(np.asarray(mask, dtype=bool), skeleton.dim, axis=1)
    if not skeleton.has_root:
        flat = np.where(fmask, poses.reshape(T, -1), 0.0).astype(np.float32)
        return flat, fmask
    if root is None:
        raise CheckpointError(f"skeleton {skeleton.name} needs a root trajectory")
    root = np.asarray(root, dtype=np.float64)
    yaw = facing_yaw(poses.astype(np.float64), skeleton)
    local = rotate_y(poses.astype(np.float64), -yaw)
    flat = np.where(fmask, local.reshape(T, -1), 0.0).astype(np.float32)
    step = np.zeros((T, 3))
    step[1:] = np.diff(root, axis=0)
    step = rotate_y(step[:, None, :], -yaw)[:, 0]
    r = np.zeros((T, 4))
    r[:, 0], r[:, 1], r[:, 2] = step[:, 0], root[:, 1], step[:, 2]
    r[1:, 3] = _wrap(np.diff(yaw))
    rmask = np.ones((T, 4), bool)
    rmask[0, [0, 2, 3]] = False
    return np.concatenate([flat, r.astype(np.float32)], axis=1), np.concatenate([fmask, rmask], 1)


@dataclass
class RootState:
    """Where a decoded stream stands: heading (radians) and floor position (x, z)."""

    yaw: float = 0.0
    x: float = 0.0
    z: float = 0.0


def decode_channels(
    channels: np.ndarray, skeleton: Skeleton, start: RootState | None = None
) -> tuple[np.ndarray, np.ndarray | None, RootState]:
    """Channels (T, P) in skeleton units -> joints (T, J, D), root (T, 3) | None, end state.

    The inverse of ``encode_poses``: turns and displacements are integrated from ``start``
    (default: heading 0 at the origin), so a stream decoded frame by frame equals one decoded
    whole.
    """
    T = len(channels)
    n = skeleton.pose_dim
    joints = channels[:, :n].reshape(T, skeleton.n_joints, skeleton.dim).astype(np.float64)
    if not skeleton.has_root:
        return joints.astype(np.float32), None, start or RootState()
    st = start or RootState()
    r = channels[:, n:].astype(np.float64)
    yaw = st.yaw + np.cumsum(r[:, 3])
    joints = rotate_y(joints, yaw)
    step = rotate_y(np.stack([r[:, 0], np.zeros(T), r[:, 2]], axis=1)[:, None, :], yaw)[:, 0]
    x = st.x + np.cumsum(step[:, 0])
    z = st.z + np.cumsum(step[:, 2])
    root = np.stack([x, r[:, 1], z], axis=1)
    end = RootState(float(yaw[-1]), float(x[-1]), float(z[-1])) if T else st
    return joints.astype(np.float32), root.astype(np.float32), end


def decode_frame(
    channels: np.ndarray, skeleton: Skeleton, start: RootState
) -> tuple[np.ndarray, np.ndarray | None, RootState]:
    """``decode_channels`` for one frame (P,) -> joints (J, D), root (3,) | None, end state.

    The same arithmetic in the same order, without the array set-up that dominates at T = 1
    (the live path: a fifth of the cost of a whole model step).
    """
    n = skeleton.pose_dim
    joints = channels[:n].reshape(skeleton.n_joints, skeleton.dim).astype(np.float64)
    if not skeleton.has_root:
        return joints.astype(np.float32), None, start
    r = channels[n:].astype(np.float64)
    yaw = start.yaw + r[3:4]  # (1,): as the cumulative sum of one frame
    c, s = np.cos(yaw), np.sin(yaw)
    out = joints.copy()
    out[:, 0] = joints[:, 0] * c - joints[:, 2] * s
    out[:, 2] = joints[:, 0] * s + joints[:, 2] * c
    dx = r[0:1] * c - r[2:3] * s
    dz = r[0:1] * s + r[2:3] * c
    x, z = start.x + dx, start.z + dz
    root = np.array([x[0], r[1], z[0]], dtype=np.float32)
    return out.astype(np.float32), root, RootState(float(yaw[0]), float(x[0]), float(z[0]))


@dataclass
class Normalisation:
    """Per-channel mean and std of features (F,) and pose channels (P,), float32."""

    feature_mean: np.ndarray
    feature_std: np.ndarray
    pose_mean: np.ndarray
    pose_std: np.ndarray

    def to_dict(self) -> dict[str, torch.Tensor]:
        return {k: torch.from_numpy(np.asarray(v, np.float32)) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict) -> Normalisation:
        return cls(**{k: np.asarray(d[k], dtype=np.float32) for k in cls.__dataclass_fields__})


@dataclass
class Checkpoint:
    """A loaded checkpoint: the model (eval mode) and its metadata."""

    model: DanceModel
    skeleton: Skeleton
    feature_config: FeatureConfig
    norm: Normalisation
    training: dict
    metrics: dict
    path: Path | None = None
    rig: Rig | None = None

    @property
    def arch(self) -> str:
        return self.model.config.arch


def plain(obj: object) -> object:
    """``obj`` with numpy values, paths and tuples made into types ``weights_only`` loads."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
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
    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)
    return path


def _read(path: Path) -> dict:
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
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
) -> Checkpoint:
    """Load and check a checkpoint.

    Args:
        path: the ``.pt`` file.
        skeleton: if given, the skeleton name the caller needs.
        feature_config: if given, the feature settings the caller will feed.

    Raises:
        CheckpointError: missing, truncated or foreign file; another skeleton or feature layout
            than asked for or than this version of livedance defines; weights that do not fit.
    """
    path = Path(path)
    ckpt = _read(path)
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
        model = DanceModel(cfg)
        try:
            model.load_state_dict(ckpt["state_dict"])
        except (RuntimeError, TypeError) as err:
            first = str(err).strip().splitlines()[0]
            raise CheckpointError(f"{path}: weights do not fit the model ({first})") from None
        norm = Normalisation.from_dict(ckpt["norm"])
        if norm.feature_mean.shape != (fc.dim,) or norm.pose_mean.shape != (cfg.pose_dim,):
            raise CheckpointError(f"{path}: normalisation statistics have the wrong size")
        rig = None
        if ckpt.get("rig") is not None:
            try:
                rig = Rig.from_dict(ckpt["rig"], sk)
            except CheckpointError as err:
                raise CheckpointError(f"{path}: {err}") from None
    except KeyError as err:
        raise CheckpointError(f"{path} lacks the entry {err.args[0]!r}") from None
    model.eval()
    return Checkpoint(
        model, sk, fc, norm, ckpt.get("training", {}), ckpt.get("metrics", {}), path, rig
    )


class Dancer:
    """A trained model ready to dance: raw features in, poses in skeleton units out.

    Uses one CPU thread by default (``threads``) and never builds an autograd graph. The
    recurrent architectures step in compiled code (``livedance.faststep``, the same network
    without PyTorch's per-operation overhead; ``fast=False`` keeps ``DanceModel.step``); live
    steps and ``generate`` run the same step, frame after frame. When the
    checkpoint has a rig (``livedance.rig``) every bone of the output is held to the training
    data's length (``rigid``, default on); the network's own feedback is left as it made it.
    """

    def __init__(
        self,
        ckpt: Checkpoint,
        *,
        threads: int | None = 1,
        rigid: bool = True,
        fast: bool = True,
    ) -> None:
        if threads is not None:
            torch.set_num_threads(threads)
        self.checkpoint = ckpt
        self.model = ckpt.model.eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.skeleton: Skeleton = ckpt.skeleton
        self.feature_config: FeatureConfig = ckpt.feature_config
        n = ckpt.norm
        self._fmean, self._fstd = n.feature_mean, n.feature_std  # float32, (F,)
        self._pmean = n.pose_mean.astype(np.float64)  # channels are decoded in float64
        self._pstd = n.pose_std.astype(np.float64)
        self.rig: Rig | None = ckpt.rig if rigid else None
        self.fast: FastStep | None = fast_step_for(self.model) if fast else None
        self.state: State | FastState = {}
        self.root_state = RootState()
        self.reset()

    @property
    def fps(self) -> float:
        return self.feature_config.fps

    @property
    def arch(self) -> str:
        return self.model.config.arch

    def reset(self, seed: int = 0) -> None:
        """Start a new stream: fresh model state, root back at the origin.

        The models are deterministic; ``seed`` seeds torch for any future sampling variant.
        """
        torch.manual_seed(seed)
        self.state = self.fast.init_state() if self.fast else self.model.init_state(1)
        self.root_state = RootState()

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
        channels = self._channels(self._step_normalised(self._normalise(f)))  # (P,)
        joints, root, self.root_state = decode_frame(channels, self.skeleton, self.root_state)
        if self.rig is not None:
            joints = self.rig.apply(joints)
        return joints, root

    def _step_normalised(self, x: np.ndarray) -> np.ndarray:
        """One step of the model on a normalised frame (F,) -> normalised pose (P,)."""
        if self.fast is not None:
            return self.fast.step(x, self.state)
        with torch.inference_mode():
            y, self.state = self.model.step(torch.from_numpy(x), self.state)
        return y.numpy()

    def generate(self, features: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
        """Raw features (T, F) -> joints (T, J, D) and root (T, 3) | None, from a fresh stream.

        Runs the live step frame after frame: ``FastStep.run``, the compiled step looping over
        the frames inside one call, where the architecture has it (bit for bit what ``step``
        gives frame by frame), else ``DanceModel.generate``, which unrolls the same ``_step``.
        """
        f = np.asarray(features, dtype=np.float32)
        if f.ndim != 2 or f.shape[1] != len(self._fmean):
            raise ValueError(f"features of shape {f.shape}, expected (T, {len(self._fmean)})")
        self.reset(seed)
        x = self._normalise(f)  # (T, F): the same numbers as frame by frame
        if self.fast is not None:
            y = self.fast.run(x, self.state)
        else:
            with torch.inference_mode():
                y = self.model.generate(torch.from_numpy(x)).numpy()
        channels = self._channels(y)  # (T, P)
        joints, root, self.root_state = decode_channels(channels, self.skeleton)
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
    """Load a checkpoint (see ``load_checkpoint``) into a ``Dancer``."""
    return Dancer(
        load_checkpoint(path, skeleton=skeleton, feature_config=feature_config),
        threads=threads,
        rigid=rigid,
        fast=fast,
    )
