"""Tests of livedance.model.checkpoint and livedance.model.dancer: round trip, Dancer streaming, root encoding, clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from livedance.errors import CheckpointError
from livedance.features import FeatureConfig
from livedance.model import DEFAULT_MODEL, DETERMINISTIC_MODEL, SAMPLING_MODEL
from livedance.model.checkpoint import Normalisation, load_checkpoint, save_checkpoint
from livedance.model.dancer import load_dancer
from livedance.model.network import DanceModel, ModelConfig
from livedance.model.poses import (
    RootState,
    decode_channels,
    decode_frame,
    encode_poses,
    facing_yaw,
    pose_channel_names,
    rotate_y,
)
from livedance.skeleton import COCO18, DWM23, Skeleton

FC = FeatureConfig()


def make_checkpoint(path: Path, skeleton: Skeleton = DWM23, arch: str = "lstm-sa") -> Path:
    torch.manual_seed(1)
    pose_dim = len(pose_channel_names(skeleton))
    model = DanceModel(
        ModelConfig(arch=arch, n_features=FC.dim, pose_dim=pose_dim, hidden=8, lookback=4, kernel=2)
    )
    rng = np.random.default_rng(0)
    norm = Normalisation(
        feature_mean=rng.normal(size=FC.dim).astype(np.float32),
        feature_std=np.full(FC.dim, 2.0, np.float32),
        pose_mean=rng.normal(size=pose_dim).astype(np.float32),
        pose_std=np.full(pose_dim, 0.1, np.float32),
    )
    return save_checkpoint(
        path,
        model,
        skeleton=skeleton,
        feature_config=FC,
        norm=norm,
        training={"frames": {"train": 10}},
        metrics={"best_val_loss": 0.5},
    )


def _same(a: object, b: object, where: str = "") -> int:
    """``a`` (read without torch) is ``b`` (torch.load) with numpy arrays for tensors; returns
    the number of arrays compared."""
    if isinstance(b, torch.Tensor):
        assert isinstance(a, np.ndarray), where
        assert a.dtype == b.numpy().dtype and a.shape == tuple(b.shape), where
        np.testing.assert_array_equal(a, b.numpy(), err_msg=where)
        return 1
    if isinstance(b, dict):
        assert isinstance(a, dict) and list(a) == list(b), where
        return sum(_same(a[k], b[k], f"{where}/{k}") for k in b)
    if isinstance(b, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        return sum(_same(x, y, f"{where}[{i}]") for i, (x, y) in enumerate(zip(a, b)))
    assert type(a) is type(b) and a == b, (where, a, b)
    return 0


@pytest.mark.parametrize("which", ["tiny", "deterministic", "sampling"])
def test_the_torch_free_reader_reads_what_torch_load_reads(tmp_path: Path, which: str) -> None:
    from livedance.model import torchzip

    if which == "tiny":
        path = make_checkpoint(tmp_path / "m.pt")
        raw = torch.load(path, weights_only=True)  # a bool, an int64 and a 0-d tensor as well
        raw["extra"] = {
            "mask": torch.tensor([True, False]),
            "n": torch.arange(3),
            "s": torch.tensor(2.5),
        }
        raw["extra"]["view"] = torch.arange(12.0).reshape(3, 4).t()  # strided, storage offset 0
        raw["extra"]["slice"] = torch.arange(10, dtype=torch.float64)[3:7]  # offset 3
        torch.save(raw, path)
    else:
        path = DETERMINISTIC_MODEL if which == "deterministic" else SAMPLING_MODEL
        if not path.is_file():
            pytest.skip(f"{path} not present")
    assert _same(torchzip.load(path), torch.load(path, weights_only=True)) >= 20
    a = load_checkpoint(path, reader="numpy")
    b = load_checkpoint(path, reader="torch")
    assert a.config == b.config and list(a.weights) == list(b.weights)
    for k, v in b.weights.items():
        np.testing.assert_array_equal(a.weights[k], v)
    for k in ("feature_mean", "feature_std", "pose_mean", "pose_std"):
        np.testing.assert_array_equal(getattr(a.norm, k), getattr(b.norm, k))


def test_the_torch_free_reader_refuses_other_objects(tmp_path: Path) -> None:
    import os

    good = make_checkpoint(tmp_path / "good.pt")
    raw = torch.load(good, weights_only=True)
    raw["evil"] = os.getcwd  # a global no checkpoint holds
    torch.save(raw, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match="not a livedance checkpoint"):
        load_checkpoint(tmp_path / "evil.pt", reader="numpy")
    with pytest.raises(CheckpointError, match="not a livedance checkpoint"):
        load_checkpoint(tmp_path / "evil.pt", reader="torch")


def test_a_type_the_torch_free_reader_does_not_know_goes_to_torch_load(tmp_path: Path) -> None:
    from livedance.model import torchzip

    raw = torch.load(make_checkpoint(tmp_path / "good.pt"), weights_only=True)
    raw["training"]["shape"] = torch.Size([2, 3])  # weights_only allows it; torchzip does not
    torch.save(raw, tmp_path / "size.pt")
    with pytest.raises(torchzip.RefusedGlobal, match="torch.Size"):
        torchzip.load(tmp_path / "size.pt")
    ck = load_checkpoint(tmp_path / "size.pt", reader="numpy")
    assert ck.training["shape"] == (2, 3) and ck.arch == "lstm-sa"


def test_the_torch_free_reader_checks_the_weight_shapes(tmp_path: Path) -> None:
    def wrong_shape(raw: dict) -> None:
        raw["state_dict"]["head.bias"] = torch.zeros(5)

    bad = _resave(make_checkpoint(tmp_path / "good.pt"), tmp_path / "b.pt", w=wrong_shape)
    for reader in ("numpy", "torch"):
        with pytest.raises(CheckpointError, match="weights do not fit"):
            load_checkpoint(bad, reader=reader)


def test_round_trip_keeps_weights_and_metadata(tmp_path: Path) -> None:
    path = make_checkpoint(tmp_path / "m.pt")
    raw = torch.load(path, weights_only=True)
    assert raw["arch"] == "lstm-sa" and raw["skeleton"]["name"] == "dwm23"
    ck = load_checkpoint(path)
    assert ck.model.config == ModelConfig(**raw["model_args"])
    for k, v in raw["state_dict"].items():
        assert torch.equal(ck.model.state_dict()[k], v)
    assert ck.feature_config == FC
    assert ck.training == {"frames": {"train": 10}}
    assert ck.metrics == {"best_val_loss": 0.5}
    assert np.array_equal(ck.norm.pose_std, raw["norm"]["pose_std"].numpy())


@pytest.mark.parametrize(("skeleton", "arch"), [(DWM23, "lstm-sa"), (COCO18, "cnn")])
def test_dancer_step_equals_generate_in_skeleton_units(
    tmp_path: Path, skeleton: Skeleton, arch: str
) -> None:
    dancer = load_dancer(make_checkpoint(tmp_path / "m.pt", skeleton, arch))
    feats = np.random.default_rng(2).normal(size=(30, FC.dim)).astype(np.float32)
    joints, root = dancer.generate(feats)
    assert joints.shape == (30, skeleton.n_joints, skeleton.dim) and joints.dtype == np.float32
    dancer.reset()
    stepped = [dancer.step(f) for f in feats]
    np.testing.assert_allclose(np.stack([s[0] for s in stepped]), joints, rtol=1e-4, atol=1e-5)
    if skeleton.has_root:
        assert root.shape == (30, 3)
        np.testing.assert_allclose(np.stack([s[1] for s in stepped]), root, rtol=1e-4, atol=1e-5)
    else:
        assert root is None and all(s[1] is None for s in stepped)
    # Output is in skeleton units: near the stored pose mean (up to the dancer's heading for
    # dwm23, so compare distances from the root), not in normalised units.
    mean = dancer.checkpoint.norm.pose_mean[: skeleton.pose_dim].reshape(skeleton.n_joints, -1)
    dist = np.linalg.norm(joints, axis=-1) - np.linalg.norm(mean, axis=-1)
    assert np.abs(dist).max() < 1.0


def test_dancer_uses_one_thread_and_no_autograd(tmp_path: Path) -> None:
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)  # conftest runs tests on one thread: the Dancer must set it
        dancer = load_dancer(make_checkpoint(tmp_path / "m.pt"), fast=False)
        assert torch.get_num_threads() == 1
        assert not any(p.requires_grad for p in dancer.model.parameters())
        dancer.step(np.zeros(FC.dim, np.float32))
        assert not dancer.state["prev"].requires_grad
    finally:
        torch.set_num_threads(before)


def turning_dance(T: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """A body that spins and travels: poses (T, 23, 3) root-relative, root (T, 3)."""
    rng = np.random.default_rng(3)
    body = rng.normal(size=(23, 3)).astype(np.float64) * 0.2
    idx = {n: i for i, n in enumerate(DWM23.joint_names)}
    body[idx["hip_a"]] = [0.15, 0.0, 0.0]
    body[idx["hip_b"]] = [-0.15, 0.0, 0.0]
    body[idx["shoulder_a"]] = [0.2, 0.5, 0.0]
    body[idx["shoulder_b"]] = [-0.2, 0.5, 0.0]
    yaw = np.linspace(0.3, 7.0, T)  # more than a full turn
    poses = rotate_y(np.repeat(body[None], T, 0), yaw).astype(np.float32)
    t = np.arange(T) / 25
    root = np.stack([np.cos(t), 1.0 + 0.05 * np.sin(5 * t), 2 * t], axis=1).astype(np.float32)
    return poses, root


def test_encode_poses_uses_the_facing_frame_and_root_motion() -> None:
    poses, root = turning_dance()
    ch, m = encode_poses(poses, np.ones((40, 23), bool), root, DWM23)
    assert ch.shape == (40, 73) and m.shape == (40, 73)
    # A rigid body that only turns looks the same every frame in its own facing frame.
    np.testing.assert_allclose(ch[:, :69], np.repeat(ch[:1, :69], 40, 0), atol=1e-5)
    np.testing.assert_allclose(ch[1:, 72], (7.0 - 0.3) / 39, atol=1e-5)  # turn per frame
    np.testing.assert_allclose(ch[:, 70], root[:, 1], atol=1e-6)  # height
    assert m[0, 69:].tolist() == [False, True, False, False] and m[1:].all()


def test_decode_inverts_encode() -> None:
    poses, root = turning_dance()
    ch, _ = encode_poses(poses, np.ones((40, 23), bool), root, DWM23)
    yaw0 = float(facing_yaw(poses[:1].astype(np.float64), DWM23)[0])
    joints, got_root, end = decode_channels(
        ch, DWM23, RootState(yaw0, float(root[0, 0]), float(root[0, 2]))
    )
    np.testing.assert_allclose(joints, poses, atol=1e-5)
    np.testing.assert_allclose(got_root, root, atol=1e-5)
    # Decoding frame by frame, carrying the root state, gives the same.
    st = RootState(yaw0, float(root[0, 0]), float(root[0, 2]))
    for t in range(40):
        j, r, st = decode_channels(ch[t : t + 1], DWM23, st)
        np.testing.assert_allclose(j[0], poses[t], atol=1e-5)
        np.testing.assert_allclose(r[0], root[t], atol=1e-5)
    assert (end.yaw, end.x, end.z) == pytest.approx((st.yaw, st.x, st.z))


def test_encode_poses_zeroes_undetected_points() -> None:
    poses = np.full((2, 18, 2), 0.5, np.float32)
    mask = np.ones((2, 18), bool)
    mask[1, 4] = False
    ch, m = encode_poses(poses, mask, None, COCO18)
    assert ch[1, 8:10].tolist() == [0.0, 0.0] and m[1, 8:10].tolist() == [False, False]
    assert m.sum() == 2 * 36 - 2


def _resave(src: Path, dst: Path, **changes) -> Path:
    raw = torch.load(src, weights_only=True)
    for key, value in changes.items():
        if callable(value):
            value(raw)
        else:
            raw[key] = value
    torch.save(raw, dst)
    return dst


def _drop_weight(raw: dict) -> None:
    raw["state_dict"].pop(next(iter(raw["state_dict"])))


def _other_joints(raw: dict) -> None:
    raw["skeleton"]["joint_names"] = list(reversed(raw["skeleton"]["joint_names"]))


def _other_features(raw: dict) -> None:
    raw["feature_names"] = raw["feature_names"][:-1] + ["something_else"]


@pytest.mark.parametrize(
    ("make_bad", "message"),
    [
        (lambda d, good: d / "missing.pt", "does not exist"),
        (
            lambda d, good: _write(d / "t.pt", good.read_bytes()[: good.stat().st_size // 2]),
            "truncated",
        ),
        (lambda d, good: _write(d / "x.pt", b"hello, not a model"), "not a livedance checkpoint"),
        (
            lambda d, good: _torch_save(d / "o.pt", {"weights": torch.zeros(2)}),
            "not a livedance checkpoint",
        ),
        (lambda d, good: _resave(good, d / "v.pt", version=99), "version 99"),
        (
            lambda d, good: _resave(
                good, d / "s.pt", skeleton={"name": "horse", "joint_names": [], "dim": 3}
            ),
            "horse",
        ),
        (lambda d, good: _resave(good, d / "j.pt", j=_other_joints), "joint layout"),
        (lambda d, good: _resave(good, d / "f.pt", f=_other_features), "feature layout"),
        (lambda d, good: _resave(good, d / "w.pt", w=_drop_weight), "weights do not fit"),
    ],
)
def test_bad_checkpoints_are_clear_errors(tmp_path: Path, make_bad, message: str) -> None:
    good = make_checkpoint(tmp_path / "good.pt")
    bad = make_bad(tmp_path, good)
    with pytest.raises(CheckpointError, match=message) as err:
        load_dancer(bad)
    assert str(bad) in str(err.value)


def test_asking_for_another_skeleton_or_features_is_an_error(tmp_path: Path) -> None:
    path = make_checkpoint(tmp_path / "m.pt")
    with pytest.raises(CheckpointError, match="dwm23 model, not coco18"):
        load_checkpoint(path, skeleton="coco18")
    with pytest.raises(CheckpointError, match="other feature settings"):
        load_checkpoint(path, feature_config=FeatureConfig(n_mfcc=13))
    assert load_checkpoint(path, skeleton="dwm23", feature_config=FeatureConfig()).arch == "lstm-sa"


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _torch_save(path: Path, obj: object) -> Path:
    torch.save(obj, path)
    return path


@pytest.mark.skipif(not DEFAULT_MODEL.is_file(), reason="shipped model not present")
def test_shipped_model_dances() -> None:
    before = torch.get_num_threads()
    try:
        dancer = load_dancer()
        assert dancer.skeleton.name == "dwm23" and dancer.arch == "lstm-sa"
        assert dancer.feature_config == FeatureConfig()
        # the weights (3.9 MB) and the codebook: 512 pieces x 8 real windows of 11 frames (13 MB)
        assert DEFAULT_MODEL.stat().st_size < 20 * 2**20
        feats = np.random.default_rng(0).normal(size=(100, FC.dim)).astype(np.float32)
        joints, root = dancer.generate(feats)
        assert np.isfinite(joints).all() and np.isfinite(root).all()
        assert np.abs(joints).max() < 3.0  # metres, root-relative
        assert np.abs(np.diff(joints, axis=0)).mean() > 1e-4  # it moves
        # the default is the sampling model: the same seed, the same dance; another, another
        assert DEFAULT_MODEL == SAMPLING_MODEL and dancer.samples
        again, _ = dancer.generate(feats)
        np.testing.assert_array_equal(again, joints)
        other, _ = dancer.generate(feats, seed=1)
        assert np.abs(other - joints).mean() > 1e-4
        # the paper's deterministic model ships beside it, and has no draws
        paper = load_dancer(DETERMINISTIC_MODEL)
        assert not paper.samples and DETERMINISTIC_MODEL.stat().st_size < 8 * 2**20
        a, _ = paper.generate(feats)
        b, _ = paper.generate(feats, seed=1)
        np.testing.assert_array_equal(a, b)
        assert np.isfinite(a).all() and np.abs(np.diff(a, axis=0)).mean() > 1e-4
    finally:
        torch.set_num_threads(before)


def test_decode_frame_equals_decode_channels_frame_by_frame() -> None:
    rng = np.random.default_rng(4)
    channels = rng.normal(size=(25, len(pose_channel_names(DWM23)))) * 0.3
    joints, root, end = decode_channels(channels, DWM23)
    st = RootState()
    for t in range(len(channels)):
        j, r, st = decode_frame(channels[t], DWM23, st)
        np.testing.assert_array_equal(j, joints[t])
        np.testing.assert_array_equal(r, root[t])
    assert (st.yaw, st.x, st.z) == pytest.approx((end.yaw, end.x, end.z), abs=1e-12)
    flat = rng.normal(size=(len(pose_channel_names(COCO18)),))
    j, r, _ = decode_frame(flat, COCO18, RootState())
    assert r is None and j.shape == (18, 2)


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_weights_are_refused_when_loaded(tmp_path, value):
    from helpers import music, one_error_line, run_cli, tiny_checkpoint, write_wav

    path = tiny_checkpoint(tmp_path / "ok.pt")
    ckpt = torch.load(path, weights_only=True)
    next(iter(ckpt["state_dict"].values())).view(-1)[3] = value
    torch.save(ckpt, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="holds non-finite weights"):
        load_checkpoint(tmp_path / "bad.pt")
    wav = write_wav(tmp_path / "a.wav", music(2.0, 22050), 22050)
    r = run_cli("replay", str(wav), "--model", str(tmp_path / "bad.pt"), "--quiet")
    assert "holds non-finite weights" in one_error_line(r) and "bad.pt" in r.stderr


@pytest.mark.skipif(not SAMPLING_MODEL.is_file(), reason="shipped model not present")
def test_the_default_model_is_what_make_train_builds() -> None:
    """The shipped sampling checkpoint records the settings of ``configs/lstm-sa-sampling.toml``
    (what ``make train`` reads), a fixed number of epochs that all ran, so that the config, not
    the machine's speed, decides the model."""
    import dataclasses

    from livedance.train.config import TrainConfig, load_config

    run = load_config(SAMPLING_MODEL.parents[1] / "configs" / "lstm-sa-sampling.toml")
    ck = load_checkpoint(SAMPLING_MODEL, reader="numpy")
    recorded, want = ck.training["train_config"], dataclasses.asdict(run.train)
    assert recorded == {k: want[k] for k in recorded}
    # a setting added after the model was trained is at its default (off) in the config
    later = [k for k in want if k not in recorded]
    assert {k: want[k] for k in later} == {k: getattr(TrainConfig(), k) for k in later}
    assert ck.training["stopped"] == "epochs" and ck.training["epochs_run"] == run.train.epochs
    built = run.model_config(ck.config.n_features, ck.config.pose_dim)  # sizes from the data
    assert built == ck.config
