"""Tests of livedance.train.loop: a few steps on tiny data, seeds, early stopping, the CLI command."""

from __future__ import annotations

import json
import math
import os
import wave
from pathlib import Path

import numpy as np
import pytest
import torch

from livedance.cli.main import main
from livedance.data import Sequence
from livedance.errors import ConfigError
from livedance.model.checkpoint import Normalisation, load_checkpoint
from livedance.model.network import ModelConfig
from livedance.skeleton import COCO18, DWM23
from livedance.train.config import TrainConfig
from livedance.train.loop import BoneLoss, loss_plot_path, teacher_pattern, train_model

TINY = dict(hidden=8, enc_layers=1, dec_layers=1, lookback=4)


@pytest.fixture(autouse=True)
def _keep_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def dwm_sequences(n: int = 3, frames: int = 60) -> list[Sequence]:
    """Tiny dwm23 sequences whose motion follows the music feature 0 (learnable)."""
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        t = np.arange(frames) / 25.0
        phase = np.sin(2 * np.pi * (1 + i * 0.3) * t).astype(np.float32)
        feats = rng.normal(size=(frames, 28)).astype(np.float32) * 0.1
        feats[:, 0] = phase
        base = rng.normal(size=(23, 3)).astype(np.float32) * 0.3
        poses = base[None] + 0.1 * phase[:, None, None]
        root = np.stack([t * 0.5, np.full(frames, 1.0), 0.2 * t], axis=1).astype(np.float32)
        out.append(
            Sequence(
                f"S{i}",
                "W",
                feats,
                poses.astype(np.float32),
                np.ones((frames, 23), bool),
                root,
                25.0,
                DWM23,
                Path("none.mp3"),
                0.0,
            )
        )
    return out


def tiny_train(**kw) -> TrainConfig:
    args = dict(
        epochs=2,
        batch_size=4,
        chunk=12,
        chunks_per_epoch=8,
        teacher_frames=2,
        free_frames=2,
        warmup_epochs=1,
        threads=1,
    )
    args.update(kw)
    return TrainConfig(**args)


def test_teacher_pattern_alternates_truth_and_own_output() -> None:
    cfg = TrainConfig(teacher_frames=2, free_frames=3)
    assert teacher_pattern(7, cfg, auto=True).tolist() == [1, 1, 0, 0, 0, 1, 1]
    assert teacher_pattern(4, cfg, auto=True, phase=1).tolist() == [1, 0, 0, 0]
    assert teacher_pattern(4, cfg, auto=False).tolist() == [1, 1, 1, 1]


def test_rollout_schedule_grows_free_frames_and_chunks_after_the_warm_up() -> None:
    cfg = TrainConfig(
        chunk=50, chunk_end=75, free_frames=10, free_frames_end=40, grow_epochs=10, warmup_epochs=3
    )
    assert cfg.schedule(1) == cfg.schedule(3) == (50, 10)  # teacher forcing: the start values
    assert cfg.schedule(8) == (62, 25)  # halfway
    assert cfg.schedule(13) == cfg.schedule(100) == (75, 40)
    assert teacher_pattern(8, cfg, auto=True, free=3).tolist() == [1] * 5 + [0] * 3
    assert TrainConfig(chunk=50, free_frames=10).schedule(99) == (50, 10)  # no schedule
    with pytest.raises(ConfigError, match="chunk_end"):
        TrainConfig(chunk=50, chunk_end=40)


def test_training_follows_the_rollout_schedule(monkeypatch) -> None:
    import livedance.train.loop as loop

    lengths, real = [], loop.sample_chunks

    def recording(data, n, length, *args, **kw):  # the real sampler, lengths noted
        lengths.append(length)
        return real(data, n, length, *args, **kw)

    monkeypatch.setattr(loop, "sample_chunks", recording)
    seqs = dwm_sequences()
    cfg = tiny_train(epochs=3, warmup_epochs=1, chunk_end=16, free_frames_end=6, grow_epochs=2)
    mc = ModelConfig(n_features=28, pose_dim=73, **TINY)
    res = train_model(seqs[:2], seqs[2:], mc, cfg, DWM23, progress=False)
    assert res.epochs_run == 3 and all(math.isfinite(v) for v in res.history["train"])
    assert sorted(set(lengths)) == [12, 14, 16]  # epochs 1 (warm-up), 2 (halfway), 3 (grown)


def test_bone_loss_sees_stretched_bones_and_ignores_undetected_joints() -> None:
    norm = Normalisation(
        np.zeros(28, np.float32),
        np.ones(28, np.float32),
        np.zeros(36, np.float32),
        np.ones(36, np.float32),
    )
    loss = BoneLoss(COCO18, norm)
    pose = torch.rand(1, 3, 36, generator=torch.Generator().manual_seed(0))
    mask = torch.ones(1, 3, 36, dtype=torch.bool)
    assert loss(pose, pose, mask).item() == pytest.approx(0.0, abs=1e-9)
    # Rigidly moving the whole body keeps every bone length.
    assert loss(pose + 0.3, pose, mask).item() == pytest.approx(0.0, abs=1e-9)
    wrist, elbow = (COCO18.joint_names.index(n) for n in ("r_wrist", "r_elbow"))
    stretched = pose.clone()
    forearm = pose[..., 2 * wrist : 2 * wrist + 2] - pose[..., 2 * elbow : 2 * elbow + 2]
    # the wrist 0.5 further from the elbow, along the forearm: that bone 0.5 longer, whatever
    # the random pose (a move along x alone left it within 0.01 of its length on 1 pose in 10)
    stretched[..., 2 * wrist : 2 * wrist + 2] += 0.5 * forearm / forearm.norm(dim=-1, keepdim=True)
    assert loss(stretched, pose, mask).item() > 0.01
    mask[..., 2 * wrist : 2 * wrist + 2] = False  # wrist undetected: its bone does not count
    assert loss(stretched, pose, mask).item() == pytest.approx(0.0, abs=1e-9)


def test_a_few_steps_reduce_the_loss() -> None:
    seqs = dwm_sequences()
    res = train_model(
        seqs[:2],
        seqs[2:],
        ModelConfig(n_features=28, pose_dim=73, **TINY),
        tiny_train(epochs=4, lr=0.01, warmup_epochs=4),
        DWM23,
        progress=False,
    )
    assert len(res.history["train"]) == 4 and len(res.history["val"]) == 4
    assert res.history["train"][-1] < res.history["train"][0]
    assert all(math.isfinite(v) for v in res.history["val"])
    # Normalisation comes from the training sequences only.
    np.testing.assert_allclose(
        res.norm.feature_mean[0],
        np.concatenate([s.features[:, 0] for s in seqs[:2]]).mean(),
        atol=1e-6,
    )
    f = res.norm.features(seqs[2].features)  # any song, as the training songs were
    assert f.dtype == np.float32 and f.shape == seqs[2].features.shape
    np.testing.assert_allclose(f.mean(0), (seqs[2].features.mean(0) - res.norm.feature_mean)
                               / res.norm.feature_std, rtol=1e-4, atol=1e-4)  # fmt: skip
    # The rig holds generated bones to the training sequences' mean lengths.
    train_lengths = DWM23.bone_lengths(np.concatenate([s.poses for s in seqs[:2]])).mean(0)
    rigid = DWM23.bone_lengths(res.rig.apply(seqs[2].poses + 0.05))
    np.testing.assert_allclose(rigid, np.broadcast_to(train_lengths, rigid.shape), atol=1e-5)


def test_same_seed_same_model_other_seed_other_model() -> None:
    seqs = dwm_sequences()
    mc = ModelConfig(n_features=28, pose_dim=73, **TINY)
    a, b, c = (
        train_model(seqs[:2], seqs[2:], mc, tiny_train(seed=s), DWM23, progress=False)
        for s in (5, 5, 6)
    )
    sa, sb, sc = (r.model.state_dict() for r in (a, b, c))
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)


def test_early_stopping_when_validation_does_not_improve() -> None:
    seqs = dwm_sequences()
    mc = ModelConfig(n_features=28, pose_dim=73, **TINY)
    # A learning rate far below float32 resolution leaves the weights, hence the loss, unchanged.
    res = train_model(
        seqs[:2],
        seqs[2:],
        mc,
        tiny_train(epochs=10, lr=1e-30, patience=2, warmup_epochs=0),
        DWM23,
        progress=False,
    )
    assert res.epochs_run == 3 and res.best_epoch == 1
    assert "early stopping" in res.stopped
    # while a rollout schedule grows (epochs 1-4 here), patience does not run out
    grow = tiny_train(epochs=10, lr=1e-30, patience=2, warmup_epochs=0, grow_epochs=4,
                      chunk_end=16, free_frames_end=4)  # fmt: skip
    res = train_model(seqs[:2], seqs[2:], mc, grow, DWM23, progress=False)
    assert res.epochs_run == 6 and "early stopping" in res.stopped


def write_wav(path: Path, seconds: float, rate: int = 22050, freq: float = 220.0) -> None:
    t = np.arange(int(seconds * rate)) / rate
    beat = (np.sin(2 * np.pi * 2 * t) > 0.95).astype(np.float64)
    x = 0.3 * np.sin(2 * np.pi * freq * t) + 0.5 * beat * np.sin(2 * np.pi * 1000 * t)
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes((x * 32767).astype("<i2").tobytes())


def write_openpose_dataset(root: Path, n_seq: int = 3, frames: int = 40) -> Path:
    """Generated OpenPose JSON: one folder per sequence with frames and audio.wav."""
    rng = np.random.default_rng(1)
    base = rng.uniform(200, 400, size=(18, 2))
    for s in range(n_seq):
        d = root / f"dance{s}"
        d.mkdir(parents=True)
        for i in range(frames):
            xy = base + 20 * np.sin(i / 4 + s) + rng.normal(size=(18, 2))
            conf = np.full((18, 1), 0.9)
            conf[(i + s) % 18] = 0.0  # one undetected point per frame
            kp = np.concatenate([xy, conf], axis=1).ravel().tolist()
            (d / f"dance{s}_{i:012d}_keypoints.json").write_text(
                json.dumps({"version": 1.3, "people": [{"pose_keypoints_2d": kp}]})
            )
        write_wav(d / "audio.wav", frames / 25.0, freq=220.0 * (s + 1))
    return root


def test_cli_trains_a_coco18_model_from_openpose_json(tmp_path: Path, capsys) -> None:
    data = write_openpose_dataset(tmp_path / "op")
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(
        "[model]\nhidden = 8\nenc_layers = 1\ndec_layers = 1\nlookback = 4\n"
        "[train]\nbatch_size = 4\nchunk = 10\nchunks_per_epoch = 8\n"
        "warmup_epochs = 1\nthreads = 1\n"
    )
    out = tmp_path / "coco.pt"
    rc = main(
        [
            "train",
            "--data",
            str(data),
            "--arch",
            "lstm-sa",
            "--config",
            str(cfg),
            "--epochs",
            "2",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    ck = load_checkpoint(out, skeleton="coco18")
    assert ck.arch == "lstm-sa" and ck.model.config.pose_dim == COCO18.pose_dim
    assert ck.rig is None  # 2D keypoints: apparent bone lengths change with every turn
    assert ck.training["epochs_run"] == 2
    assert sum(len(v) for v in ck.training["sequences"].values()) == 3
    assert len(ck.metrics["val_loss"]) == 2
    png = loss_plot_path(out)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The coco18 model runs and emits normalised 2D coordinates, no root.
    from livedance.model.dancer import Dancer

    joints, root = Dancer(ck).generate(np.zeros((5, 28), np.float32))
    assert joints.shape == (5, 18, 2) and root is None


def test_training_pins_pytorchs_avx2_kernels_where_the_cpu_has_them(tmp_path: Path) -> None:
    import subprocess
    import sys

    from livedance.cli.train import KERNELS, cpu_flags, pin_kernels

    env: dict = {}
    assert pin_kernels(env, {"sse2", "avx2", "avx512f"}) == KERNELS == "avx2"
    assert env == {"ATEN_CPU_CAPABILITY": "avx2"}
    env = {"ATEN_CPU_CAPABILITY": "default"}  # the user's own choice is kept
    assert pin_kernels(env, {"avx2"}) is None and env == {"ATEN_CPU_CAPABILITY": "default"}
    env = {}
    assert pin_kernels(env, {"sse2", "neon"}) is None and env == {}  # a CPU without them
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx2\nbugs\t\t: none\n")
    assert cpu_flags(info) == {"fpu", "sse2", "avx2"} and cpu_flags(tmp_path / "none") == set()
    if "avx2" not in cpu_flags():
        pytest.skip("this CPU has no AVX2: nothing to pin")
    data = write_openpose_dataset(tmp_path / "op")
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("[model]\nhidden = 8\nenc_layers = 1\ndec_layers = 1\nlookback = 4\n"
                   "[train]\nbatch_size = 4\nchunk = 10\nchunks_per_epoch = 8\nthreads = 1\n")  # fmt: skip
    out = tmp_path / "pinned.pt"
    run_env = {k: v for k, v in os.environ.items() if k != "ATEN_CPU_CAPABILITY"}
    r = subprocess.run([sys.executable, "-m", "livedance", "train", "--data", str(data),
                        "--config", str(cfg), "--epochs", "1", "--out", str(out), "--quiet"],
                       env=run_env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert load_checkpoint(out, skeleton="coco18").training["cpu_kernels"] == "AVX2"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--data", "/nonexistent/data"], "does not exist"),
        (["--config", "/nonexistent.toml"], "does not exist"),
        (["--epochs", "0"], "--epochs 0 must be at least 1"),
    ],
)
def test_cli_errors_are_one_line(tmp_path: Path, capsys, extra: list[str], message: str) -> None:
    args = ["train", "--data", str(tmp_path), "--out", str(tmp_path / "m.pt"), "--quiet"]
    rc = main(args + extra)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("livedance: error:") and message in err and err.count("\n") == 1


def test_chunk_weights_balance_genres() -> None:
    from livedance.train.loop import Prepared, chunk_weights

    def prep(n: int, g: str) -> Prepared:
        z = torch.zeros(n, 1)
        return Prepared("x", z, z, z.bool(), g)

    data = [prep(309, "W"), prep(309, "W"), prep(309, "W"), prep(109, "C")]
    by_length = chunk_weights(data, 10)
    np.testing.assert_allclose(by_length, [0.3, 0.3, 0.3, 0.1])
    equal = chunk_weights(data, 10, 1.0)
    assert equal[3] == pytest.approx(0.5) and equal[:3].sum() == pytest.approx(0.5)
    half = chunk_weights(data, 10, 0.5)
    assert 0.1 < half[3] < 0.5


def test_a_sampling_model_with_context_and_genre_head_trains_and_dances(tmp_path: Path) -> None:
    from livedance.features import FeatureConfig
    from livedance.model.checkpoint import save_checkpoint
    from livedance.model.dancer import Dancer

    seqs = dwm_sequences(4)
    seqs[1].genre = "C"
    seqs[3].genre = "C"
    mc = ModelConfig(n_features=28, pose_dim=73, mixtures=2, context=3, genres=2, genre_input=2, context_means=True,
                     **TINY)  # fmt: skip
    res = train_model(seqs[:2], seqs[2:], mc, tiny_train(genre_balance=1.0, genre_weight=0.5),
                      DWM23, progress=False)  # fmt: skip
    assert all(math.isfinite(v) for v in res.history["train"] + res.history["val"])
    path = save_checkpoint(tmp_path / "s.pt", res.model, skeleton=DWM23,
                           feature_config=FeatureConfig(), norm=res.norm, rig=res.rig)  # fmt: skip
    d = Dancer(load_checkpoint(path))
    assert float(d.model.genre_std.min()) > 0 and float(d.model.genre_w.abs().sum()) > 0
    joints, root = d.generate(seqs[2].features, seed=3)
    assert joints.shape == (60, 23, 3) and np.isfinite(joints).all()
    with pytest.raises(Exception, match="genres"):
        train_model(seqs[:1], seqs[2:], mc, tiny_train(), DWM23, progress=False)


def test_a_model_with_a_window_context_trains_on_it_and_dances(tmp_path: Path) -> None:
    from livedance.features import FeatureConfig
    from livedance.model.checkpoint import save_checkpoint
    from livedance.model.dancer import Dancer
    from livedance.model.sampling import context_indices, music_context
    from livedance.train.loop import compute_norm, prepare, stretched_contexts

    seqs = dwm_sequences(4)
    seqs[1].genre = "C"
    seqs[3].genre = "C"
    mc = ModelConfig(n_features=28, pose_dim=73, mixtures=2, context=3, genre_input=2,
                     context_means=True, context_window=20, context_stds=True, **TINY)  # fmt: skip
    assert mc.context_dim == 6 + 28 + 28
    norm = compute_norm(seqs[:2], DWM23)
    data = prepare(seqs[:2], norm, DWM23, 3, True, 20, True)
    f = ((seqs[0].features - norm.feature_mean) / norm.feature_std).astype(np.float32)
    want = music_context(f, context_indices(FeatureConfig().names), 3, True, 20, True)
    np.testing.assert_array_equal(data[0].features[:, 28:].numpy(), want)  # the window's form
    more = stretched_contexts(data, (0.8,), norm, mc)
    assert [c.shape[1] for c, _ in more] == [mc.context_dim]
    res = train_model(seqs[:2], seqs[2:], mc, tiny_train(genre_stretch=(0.8,)), DWM23,
                      progress=False)  # fmt: skip
    assert tuple(res.model.genre_w.shape) == (mc.context_dim, 2)
    path = save_checkpoint(tmp_path / "w.pt", res.model, skeleton=DWM23,
                           feature_config=FeatureConfig(), norm=res.norm, rig=res.rig)  # fmt: skip
    fast, slow = Dancer(load_checkpoint(path)), Dancer(load_checkpoint(path), fast=False)
    assert fast.fast is not None and slow.fast is None
    a, _ = fast.generate(seqs[2].features, seed=3)
    b, _ = slow.generate(seqs[2].features, seed=3)
    assert a.shape == (60, 23, 3) and np.isfinite(a).all()
    np.testing.assert_allclose(a, b, atol=1e-3)  # the compiled window context is the reference's
    assert fast.music_genre(seqs[2].features).shape == (60, 2)


def unit_norm(pose_dim: int) -> Normalisation:
    """Normalisation that leaves 28 features and ``pose_dim`` pose channels as they are."""
    ones, zeros = np.ones(pose_dim, np.float32), np.zeros(pose_dim, np.float32)
    return Normalisation(np.zeros(28, np.float32), np.ones(28, np.float32), zeros, ones)


def test_rhythm_loss_sees_the_metre_of_the_motion() -> None:
    """A limb swinging every 12 frames against one swinging every 16: the autocorrelation of the
    joint speed tells them apart; the same swing shifted in phase costs (nearly) nothing."""
    from livedance.train.loop import RhythmLoss

    J, T = DWM23.n_joints, 96
    P = J * 3
    norm = unit_norm(P)
    loss = RhythmLoss(DWM23, norm, max_lag=40)

    def swing(period: float, phase: float = 0.0) -> torch.Tensor:
        t = torch.arange(T, dtype=torch.float32)
        x = torch.zeros(1, T, P)
        x[0, :, 0] = torch.sin(2 * math.pi * t / period + phase).abs()  # speed peaks per period
        return x

    mask = torch.ones(1, T, P, dtype=torch.bool)
    same = loss(swing(24, 1.0), swing(24), mask).item()
    other = loss(swing(32), swing(24), mask).item()
    assert same < 0.02 < 0.1 < other, (same, other)
    out = swing(32).requires_grad_(True)
    loss(out, swing(24), mask).backward()
    assert torch.isfinite(out.grad).all() and out.grad.abs().sum() > 0
    mask[0, 5, 0] = False  # an unknown joint: the chunk does not count
    assert loss(swing(32), swing(24), mask).item() == 0.0


def test_accel_error_sees_a_zigzag_that_the_speed_term_does_not() -> None:
    from livedance.model.network import speed_error
    from livedance.train.loop import accel_error

    t = torch.arange(40, dtype=torch.float32)
    smooth = (0.1 * t).reshape(1, 40, 1)  # steady motion: 0.1 a frame
    zigzag = smooth + 0.05 * (-1.0) ** t.reshape(1, 40, 1)  # the same travel, trembling
    mask = torch.ones(1, 40, 1, dtype=torch.bool)
    assert accel_error(smooth, smooth, mask).item() == pytest.approx(0.0, abs=1e-9)
    assert (
        accel_error(zigzag, smooth, mask).item()
        > 100 * accel_error(smooth * 1.1, smooth, mask).item()
    )
    # the speed term barely tells them apart (mean |change| 0.1 vs ~0.11)
    assert speed_error(zigzag, smooth, mask).item() < 1.0 < accel_error(zigzag, smooth, mask).item()


def test_speed_over_several_frames_gives_a_tremble_no_speed() -> None:
    from livedance.model.network import speed_error

    t = torch.arange(60, dtype=torch.float32).reshape(1, 60, 1)
    still = torch.zeros(1, 60, 1)
    sway = 0.5 * torch.sin(2 * torch.pi * t / 25)  # one sway a second, as a dance moves
    # period 4 (6.25 Hz), in place, as E1 trembled; as fast frame to frame as the sway
    step = (sway[:, 1:] - sway[:, :-1]).abs().mean()
    tremble = step * torch.sin(torch.pi * t / 2)
    mask = torch.ones(1, 60, 1, dtype=torch.bool)
    # frame to frame, the tremble meets the speed term: nothing to gain by moving as the
    # dance does
    assert speed_error(tremble, sway, mask).item() < 0.01
    assert speed_error(still, sway, mask).item() == pytest.approx(1.0, rel=0.05)
    # over 4 frames it is no speed at all: as far from the sway as standing still
    lag4 = speed_error(tremble, sway, mask, lag=4).item()
    assert lag4 == pytest.approx(speed_error(still, sway, mask, lag=4).item(), rel=1e-3)
    assert speed_error(sway, sway, mask, lag=4).item() == pytest.approx(0.0, abs=1e-9)
    # the mask is shifted with the lag: an unknown frame drops the pairs it is in
    half = mask.clone()
    half[:, 30:] = False
    assert speed_error(sway[:, :30], sway[:, :30] * 2, None, lag=4).item() == pytest.approx(
        speed_error(sway, sway * 2, half, lag=4).item()
    )


def test_speed_lag_is_a_train_setting() -> None:
    from livedance.errors import ConfigError
    from livedance.train.config import TrainConfig

    assert TrainConfig().speed_lag == 1  # the shipped recipes measure frame to frame
    with pytest.raises(ConfigError, match="speed_lag"):
        TrainConfig(speed_lag=0)


def test_band_error_makes_a_tremble_cost_more_than_standing_still() -> None:
    from livedance.model.network import speed_error
    from livedance.train.loop import band_error

    t = torch.arange(60, dtype=torch.float32).reshape(1, 60, 1)
    sway = 0.5 * torch.sin(2 * torch.pi * t / 25)
    step = (sway[:, 1:] - sway[:, :-1]).abs().mean()
    mask = torch.ones(1, 60, 1, dtype=torch.bool)
    still = torch.zeros_like(sway)
    assert band_error(sway, sway, mask).item() == pytest.approx(0.0, abs=1e-9)
    for period in (4, 8):  # 6.25 Hz (E1's tremble), 3.1 Hz (E6's): as fast as the sway
        tremble = torch.sin(2 * torch.pi * t / period)
        tremble = tremble * step / (tremble[:, 1:] - tremble[:, :-1]).abs().mean()
        assert speed_error(tremble, sway, mask).item() < 0.1  # the speed term is content
        assert band_error(tremble, sway, mask).item() > band_error(still, sway, mask).item()
    # some of the sway is better than none, and the closer the better
    assert (
        band_error(sway, sway, mask)
        < band_error(0.8 * sway, sway, mask)
        < band_error(0.4 * sway, sway, mask)
        < band_error(still, sway, mask)
    )
    # a channel with an unknown frame is left out
    two = torch.cat([sway, sway], 2)
    half = torch.ones(1, 60, 2, dtype=torch.bool)
    half[0, 10, 1] = False
    assert band_error(torch.cat([sway, still], 2), two, half).item() == pytest.approx(0.0, abs=1e-9)


def test_style_critic_tells_the_genres_apart_and_pulls_the_dance_towards_its_genre() -> None:
    from livedance.train.style import StyleCritic

    rng = np.random.default_rng(1)
    t = np.arange(400) / 25.0

    def dance(hz: float, amp: float) -> torch.Tensor:  # normalised channels (T, 73)
        base = rng.normal(size=73)
        x = base + amp * np.sin(2 * np.pi * hz * t + rng.normal(size=(73, 1))).T
        return torch.from_numpy((x + 0.02 * rng.normal(size=x.shape)).astype(np.float32))

    slow = [dance(0.5, 0.4) for _ in range(3)]  # genre 0: a slow, wide sway
    fast = [dance(2.0, 0.2) for _ in range(3)]  # genre 1: quick, small steps
    critic = StyleCritic(DWM23, np.ones(73, np.float32), 50, 2)
    poses = slow[:2] + fast[:2]
    masks = [torch.ones(p.shape, dtype=torch.bool) for p in poses]
    assert critic.fit(poses, masks, [0, 0, 1, 1]) > 0.9
    held = torch.stack([slow[2][:50], fast[2][:50]])
    assert critic.logits(held).argmax(1).tolist() == [0, 1]
    right, wrong = torch.tensor([0, 1]), torch.tensor([1, 0])
    mask = torch.ones(held.shape, dtype=torch.bool)
    assert critic(held, right, mask) < critic(held, wrong, mask)
    # differentiable: the gradient moves a slow chunk towards the fast genre when asked
    x = slow[2][:50].clone()[None].requires_grad_(True)
    loss = critic(x, torch.tensor([1]), torch.ones(x.shape, dtype=torch.bool))
    loss.backward()
    with torch.no_grad():
        after = critic(x - 0.05 * x.grad / x.grad.norm(), torch.tensor([1]), mask[:1])
    assert after < loss
    # an unknown channel in the window, or a chunk shorter than it, counts for nothing
    holey = mask.clone()
    holey[0, 10, 5] = False
    assert critic(held, wrong, holey).item() == pytest.approx(
        critic(held[1:], wrong[1:], mask[1:]).item()
    )
    assert critic(held[:, :20], right, mask[:, :20]).item() == 0.0


def test_training_with_the_style_term() -> None:
    seqs = dwm_sequences(4)
    seqs[1].genre = seqs[3].genre = "C"
    mc = ModelConfig(n_features=28, pose_dim=73, **TINY)
    res = train_model(seqs[:2], seqs[2:], mc, tiny_train(style_weight=0.5), DWM23, progress=False)
    plain = train_model(seqs[:2], seqs[2:], mc, tiny_train(), DWM23, progress=False)
    assert all(math.isfinite(v) for v in res.history["train"])
    assert res.history["train"][0] > plain.history["train"][0]  # the term is in the loss
    with pytest.raises(ConfigError, match="style_weight"):
        TrainConfig(style_weight=-1.0)


def test_burn_in_starts_a_chunk_where_the_networks_own_stream_would_be() -> None:
    torch.manual_seed(0)
    mc = ModelConfig(n_features=28, pose_dim=73, **TINY)
    from livedance.model.network import DanceModel

    model = DanceModel(mc).eval()
    f = torch.randn(2, 30, 28)
    whole, _ = model.forward(f, None)
    state = model.run_free(f[:, :20])
    rest, _ = model.forward(f[:, 20:], None, state=state)
    torch.testing.assert_close(rest, whole[:, 20:])  # the same stream, continued
    fresh, _ = model.forward(f[:, 20:], None)
    assert (fresh - whole[:, 20:]).abs().max() > 1e-4  # a fresh start is not


def test_training_with_burn_in(monkeypatch) -> None:
    from livedance.model.network import DanceModel

    calls = []
    original = DanceModel.run_free

    def spy(self, features, noise=0.0):
        calls.append((features.shape[1], noise))
        return original(self, features, noise)

    monkeypatch.setattr(DanceModel, "run_free", spy)
    seqs = dwm_sequences(3)
    mc = ModelConfig(n_features=28, pose_dim=73, **TINY)
    res = train_model(seqs[:2], seqs[2:], mc, tiny_train(burn_in=20, noise=0.05), DWM23,
                      progress=False)  # fmt: skip
    assert all(math.isfinite(v) for v in res.history["train"])
    assert calls and set(calls) == {(20, 0.05)}  # after the warm-up only, every batch
    assert len(calls) == 2  # 8 chunks of 4 per epoch, the second epoch
    from livedance.errors import DataError

    with pytest.raises(DataError, match="frames a training chunk needs"):
        train_model(seqs[:2], seqs[2:], mc, tiny_train(burn_in=50), DWM23, progress=False)


def test_floor_loss_sees_a_hop_of_the_lowest_foot_and_not_the_real_dance(dwm_dir) -> None:
    from livedance.model.ground import FOOT_JOINTS
    from livedance.model.poses import encode_poses
    from livedance.train.loop import FloorLoss

    sk = json.loads((dwm_dir / "DANCE_W_31" / "skeletons.json").read_text())
    joints = np.asarray(sk["skeletons"], np.float32) * 0.01  # cm -> m, as the loader does
    root = np.asarray(sk["center"], np.float32) * 0.01
    known = np.ones(joints.shape[:2], bool)
    p, _ = encode_poses(joints, known, root, DWM23)
    norm = Normalisation(
        np.zeros(28, np.float32), np.ones(28, np.float32), p.mean(0), p.std(0) + 1e-3
    )
    floor = FloorLoss(DWM23, norm)

    def channels(r):
        p, m = encode_poses(joints, known, r, DWM23)
        x = torch.from_numpy(((p - norm.pose_mean) / norm.pose_std).astype(np.float32))[None]
        return x, torch.from_numpy(m)[None]

    real, mask = channels(root)
    base = floor(real, real, mask).item()
    assert base < 0.01  # the real dance keeps its supporting foot down
    feet = [DWM23.index(n) for n in FOOT_JOINTS]
    low = root[:, 1] + joints[:, feet, 1].min(1)
    np.testing.assert_allclose(floor.low(real)[0].numpy(), low, atol=1e-4)
    hop = root.copy()
    hop[100::50, 1] += 0.05  # the whole body 5 cm up for one frame, every 2 s
    hopped, _ = channels(hop)
    assert floor(hopped, real, mask).item() > base + 0.1
    from livedance.model.rig import fit_rig

    rig = fit_rig(DWM23, joints)
    rigged = FloorLoss(DWM23, norm, rig=rig)  # the feet where the dancer's rig puts them
    rig_low = root[:, 1] + rig.apply(joints)[:, feet, 1].min(1)
    np.testing.assert_allclose(rigged.low(real)[0].numpy(), rig_low, atol=1e-4)
    assert rigged(hopped, real, mask).item() > rigged(real, real, mask).item() + 0.1
    knee = DWM23.index("knee_a") * DWM23.dim + 1
    kneeless = mask.clone()
    kneeless[:, 100::50, knee] = False  # a knee places the rigged foot: its frames are unjudged
    assert floor(hopped, real, kneeless).item() > base + 0.1  # the network's own feet: judged
    rigged_base = rigged(real, real, mask).item()
    assert rigged(hopped, real, kneeless).item() == pytest.approx(rigged_base, abs=0.01)
    mask[:, 100::50] = False  # frames it cannot judge count for nothing
    assert floor(hopped, real, mask).item() == pytest.approx(base, abs=0.01)
    with pytest.raises(ConfigError, match="floor_weight"):
        TrainConfig(floor_weight=-1.0)


def test_chunk_streams_carry_each_row_on_through_its_song() -> None:
    from livedance.train.loop import ChunkStreams, Prepared

    data = [
        Prepared(
            f"s{i}",
            torch.arange(n, dtype=torch.float32)[:, None] + 1000 * i,
            torch.zeros(n, 3),
            torch.ones(n, 3, dtype=torch.bool),
            g,
        )  # fmt: skip
        for i, (n, g) in enumerate([(200, "W"), (120, "C")])
    ]
    streams = ChunkStreams(data, batch=6, carry=3, genre_ids={"C": 0, "W": 1})
    rng = np.random.default_rng(0)
    starts, fresh_seen = [], []
    for step in range(12):
        (f, p, m, g, _), fresh = streams.next(10, rng)
        assert f.shape == (6, 10, 1) and p.shape == (6, 10, 3) and fresh.dtype == torch.bool
        first = f[:, 0, 0]
        song = (first // 1000).long()
        assert torch.equal(g, torch.where(song == 0, 1, 0))  # each row's song's genre
        if step == 0:
            assert fresh.all()
        else:  # a row that is not fresh goes on where its last chunk ended, in the same song
            prev = starts[-1]
            assert torch.equal(first[~fresh], prev[~fresh] + 10)
        # every chunk is whole and from one song
        assert torch.equal(f[:, -1, 0] - f[:, 0, 0], torch.full((6,), 9.0))
        starts.append(first)
        fresh_seen.append(fresh)
    fresh_all = torch.stack(fresh_seen[1:])
    # no row dances more than 3 chunks in a row; the staggered rows start afresh at most steps
    run = torch.zeros(6, dtype=torch.long)
    for fr in fresh_all:
        run = torch.where(fr, 0, run + 1)
        assert (run <= 2).all()
    assert fresh_all.any(1).float().mean() > 0.5


def test_training_carries_the_state_from_chunk_to_chunk(monkeypatch) -> None:
    from livedance.model.network import DanceModel

    seen = []
    original = DanceModel.forward

    def spy(self, *args, **kw):
        st = kw.get("state")
        seen.append(None if st is None else float(st["enc0"].abs().sum()))
        return original(self, *args, **kw)

    monkeypatch.setattr(DanceModel, "forward", spy)
    seqs = dwm_sequences(3)
    mc = ModelConfig(n_features=28, pose_dim=73, **TINY)
    res = train_model(seqs[:2], seqs[2:], mc, tiny_train(carry_chunks=4), DWM23, progress=False)
    assert all(math.isfinite(v) for v in res.history["train"])
    training = seen[:4]  # 2 batches an epoch, then validation's calls, without a state
    assert training[0] is None and training[1] is not None and training[1] > 0
    with pytest.raises(ConfigError, match="carry_chunks"):
        TrainConfig(carry_chunks=3, burn_in=10)
    with pytest.raises(ConfigError, match="carry_chunks"):
        TrainConfig(carry_chunks=-1)


def test_envelope_loss_asks_for_the_speed_to_swell_as_the_dance_does() -> None:
    """A joint that swings to and fro (its speed swells and ebbs every 20 frames) against one
    that covers the same ground at an even pace, or flickers: both cost, the swing nothing."""
    from livedance.train.loop import EnvelopeLoss

    J, T = DWM23.n_joints, 75
    P = J * 3
    norm = unit_norm(P)
    loss = EnvelopeLoss(DWM23, norm)
    t = torch.arange(T, dtype=torch.float32)
    swing = torch.zeros(1, T, P)
    swing[0, :, 0] = torch.sin(2 * torch.pi * t / 40)
    mask = torch.ones(1, T, P, dtype=torch.bool)
    assert loss(swing, swing, mask).item() == pytest.approx(0.0, abs=1e-9)
    travel = (swing[0, 1:, 0] - swing[0, :-1, 0]).abs().sum()  # the same ground, evenly
    even = torch.zeros(1, T, P)
    even[0, :, 0] = t * travel / (T - 1)
    flicker = swing.clone()
    flicker[0, :, 0] += 0.02 * (-1.0) ** t  # the swing trembles frame to frame
    half = 0.5 * swing  # swells half as much
    assert loss(even, swing, mask).item() > 0.3
    assert loss(flicker, swing, mask).item() > 0.1
    assert 0 < loss(half, swing, mask).item() < loss(even, swing, mask).item()
    # a chunk with an unknown joint counts for nothing
    both = torch.cat([swing, swing])
    known = torch.ones_like(both, dtype=torch.bool)
    known[1, 30, 5] = False
    assert loss(torch.cat([swing, even]), both, known).item() == pytest.approx(0.0, abs=1e-9)


def test_stretch_features_plays_the_music_faster_or_slower() -> None:
    from livedance.features import FeatureConfig
    from livedance.train.augment import stretch_features

    names = FeatureConfig().names
    T, F = 240, len(names)
    rms, beat, bpm = names.index("log_rms"), names.index("beat"), names.index("bpm")
    mean, std = np.zeros(F), np.ones(F)
    mean[bpm], std[bpm] = 110.0, 20.0
    f = np.zeros((T, F), np.float32)
    f[:, rms] = np.sin(2 * np.pi * np.arange(T) / 20)  # a swell every 20 frames
    f[::12, beat] = 2.5  # a beat every 12 frames (normalised: 0 is no beat)
    f[:, bpm] = (125.0 - 110.0) / 20.0  # 125 bpm
    slow = stretch_features(f, 0.8, names, mean, std)
    assert slow.shape == (300, F) and slow.dtype == np.float32
    j = np.arange(280)
    np.testing.assert_allclose(slow[j, rms], np.sin(2 * np.pi * j / 25), atol=0.02)  # every 25
    beats = np.flatnonzero(slow[:, beat] > 0)
    assert len(beats) == 20 and set(np.diff(beats)) == {15}  # each beat once, 15 frames apart
    assert (slow[:, beat][slow[:, beat] <= 0] == 0).all()
    np.testing.assert_allclose(slow[:, bpm] * 20.0 + 110.0, 100.0, rtol=1e-5)  # 0.8 x 125
    fast = stretch_features(f, 1.25, names, mean, std)
    assert fast.shape == (192, F) and len(np.flatnonzero(fast[:, beat] > 0)) == 20
    np.testing.assert_array_equal(stretch_features(f, 1.0, names, mean, std), f)
    with pytest.raises(ValueError, match="positive"):
        stretch_features(f, 0.0, names, mean, std)


def test_the_genre_estimator_also_hears_the_rarer_genres_at_other_tempi() -> None:
    from livedance.train.loop import compute_norm, prepare, stretched_contexts

    seqs = dwm_sequences(4)
    seqs[1].genre = "C"
    mc = ModelConfig(n_features=28, pose_dim=73, mixtures=2, context=3,
                     genre_input=2, context_means=True, **TINY)  # fmt: skip
    norm = compute_norm(seqs, DWM23)
    data = prepare(seqs, norm, DWM23, mc.context, mc.context_means)
    more = stretched_contexts(data, (0.8, 1.25), norm, mc)
    assert [g for _, g in more] == ["C", "C"]  # the commonest genre (W) is not stretched
    assert [len(c) for c, _ in more] == [75, 48] and all(
        c.shape[1] == mc.context_dim for c, _ in more
    )
    assert stretched_contexts(data, (), norm, mc) == []
    every = stretched_contexts(data, (0.8, 1.25), norm, mc, every_genre=True)
    assert [g for _, g in every] == ["W", "W", "C", "C", "W", "W", "W", "W"]  # every song's
    assert [len(c) for c, _ in every][2:4] == [75, 48]  # the cha-cha's copies as before
    for (c, _), (c2, _) in zip(more, every[2:4]):
        np.testing.assert_array_equal(c, c2)
    plain = train_model(seqs[:2], seqs[2:], mc, tiny_train(epochs=1), DWM23, progress=False)
    cfg = tiny_train(epochs=1, genre_stretch=(0.8, 1.25))
    res = train_model(seqs[:2], seqs[2:], mc, cfg, DWM23, progress=False)
    assert not torch.equal(res.model.genre_w, plain.model.genre_w)  # the estimator heard more
    for name, p in plain.model.named_parameters():  # and the network trains on the songs alone
        assert p.shape == dict(res.model.named_parameters())[name].shape
    with pytest.raises(ConfigError, match="genre_stretch needs model.genre_input"):
        train_model(seqs[:2], seqs[2:], ModelConfig(n_features=28, pose_dim=73, **TINY), cfg,
                    DWM23, progress=False)  # fmt: skip
    stretch_all = tiny_train(epochs=1, genre_stretch=(0.8, 1.25), genre_stretch_all=True)
    res2 = train_model(seqs[:2], seqs[2:], mc, stretch_all, DWM23, progress=False)
    assert not torch.equal(res2.model.genre_w, res.model.genre_w)  # the waltz heard stretched too
    with pytest.raises(ConfigError, match="genre_stretch_all needs train.genre_stretch"):
        tiny_train(genre_stretch_all=True)


def test_level_offsets_are_what_the_extractor_hears_at_another_level() -> None:
    from helpers import music

    from livedance.features import FeatureConfig, FeatureExtractor
    from livedance.train.augment import level_offsets

    cfg = FeatureConfig()
    noise = np.random.default_rng(1).standard_normal(6 * cfg.samplerate).astype(np.float32)
    x = 0.4 * music(6.0, cfg.samplerate)[:, 0] + 0.02 * noise  # every mel band above the floor

    def heard(gain: float) -> np.ndarray:
        ex = FeatureExtractor(cfg)
        return np.concatenate([ex.push(x * np.float32(gain)), ex.flush()])

    db = -12.0  # the same song 12 dB quieter (below full scale both: the extractor clips)
    change = heard(10 ** (db / 20)) - heard(1.0)
    per_db = level_offsets(cfg, np.ones(cfg.dim))
    for name in ("log_rms", "mfcc_0"):
        k = cfg.index(name)
        assert per_db[k] != 0
        np.testing.assert_allclose(change[:, k], db * per_db[k], atol=2e-3)
    for k in [*range(1, cfg.n_mfcc), cfg.index("beat"), cfg.index("bpm")]:
        assert per_db[k] == 0
        np.testing.assert_allclose(change[:, k], 0.0, atol=2e-3)  # the timbre and the beat stay
    std = np.full(cfg.dim, 2.0)  # in normalised units: the change over the feature's spread
    np.testing.assert_allclose(level_offsets(cfg, std), per_db / 2)


def test_the_level_free_estimator_and_the_chunks_at_other_levels() -> None:
    from livedance.model.sampling import fit_genre_estimator, genre_probabilities
    from livedance.train.loop import (
        compute_norm,
        level_context_columns,
        level_shift,
        level_vector,
        prepare,
    )

    seqs = dwm_sequences(4)
    seqs[1].genre = "C"
    mc = ModelConfig(n_features=28, pose_dim=73, mixtures=2, context=3, genre_input=2,
                     context_means=True, context_window=20, context_stds=True,
                     **TINY)  # fmt: skip
    norm = compute_norm(seqs, DWM23)
    data = prepare(seqs, norm, DWM23, *mc.context_form)
    F, C = mc.n_features, mc.context_dim
    cols = level_context_columns(mc)
    assert cols == [2 * 3 + 0, 2 * 3 + 20]  # the means of mfcc_0 and log_rms
    levels = level_vector(norm, mc).numpy()
    assert levels.shape == (F + C,) and np.count_nonzero(levels) == 4
    # a song played 6 dB louder: its features and its context's means and spreads move by the
    # vector (the autocorrelations, which it leaves as they are, move too: not checked)
    f = data[0].features.numpy()
    up = Normalisation(norm.feature_mean - 6.0 * levels[:F] * norm.feature_std, norm.feature_std,
                       norm.pose_mean, norm.pose_std)  # fmt: skip
    louder = prepare([seqs[0]], up, DWM23, *mc.context_form)[0].features.numpy()
    kept = np.r_[0:F, F + 6 : F + C]  # all but the autocorrelations (2 channels x 3 lags)
    np.testing.assert_allclose(louder[:, kept], (f + 6.0 * levels)[:, kept], atol=1e-4)
    assert (levels[F : F + 6] == 0).all()
    # the level-free fit reads nothing of the level
    ctx = [d.features[:, F:].numpy() for d in data]
    labels = [0 if d.genre == "C" else 1 for d in data]
    w, b, mean, std = fit_genre_estimator(ctx, labels, 2, skip=5, every=1, exclude=cols)
    assert (w[cols] == 0).all() and (mean[cols] == 0).all() and (std[cols] == 1).all()
    shifted = ctx[0].copy()
    shifted[:, cols] += 5.0
    np.testing.assert_allclose(genre_probabilities(shifted, w, b, mean, std),
                               genre_probabilities(ctx[0], w, b, mean, std), atol=1e-6)  # fmt: skip
    assert (fit_genre_estimator(ctx, labels, 2, skip=5, every=1)[0][cols] != 0).any()
    # the chunks' levels: one per chunk, within the range
    rng = np.random.default_rng(0)
    shift = level_shift(64, 12.0, torch.from_numpy(levels), rng).numpy()
    assert shift.shape == (64, 1, F + C)
    db = shift[:, 0, F - 8] / levels[F - 8]  # log_rms's column gives each chunk's level
    assert np.abs(db).max() <= 12.0 and np.abs(db).max() > 8.0 and db.std() > 4.0
    np.testing.assert_allclose(shift[:, 0], db[:, None] * levels[None], rtol=1e-5, atol=1e-6)
    # in training: the estimator's level weights are 0, and the network trains on other levels
    plain = train_model(seqs[:2], seqs[2:], mc, tiny_train(epochs=1), DWM23, progress=False)
    free = train_model(seqs[:2], seqs[2:], mc, tiny_train(epochs=1, genre_level_free=True),
                       DWM23, progress=False)  # fmt: skip
    assert (free.model.genre_w[cols] == 0).all() and (plain.model.genre_w[cols] != 0).any()
    both = train_model(seqs[:2], seqs[2:], mc,
                       tiny_train(epochs=1, genre_level_free=True, level_db=12.0), DWM23,
                       progress=False)  # fmt: skip
    assert torch.equal(both.model.genre_w, free.model.genre_w)  # the same estimator
    assert not torch.equal(both.model.head.weight, free.model.head.weight)  # other inputs
    with pytest.raises(ConfigError, match="genre_level_free needs model.genre_input"):
        train_model(seqs[:2], seqs[2:], ModelConfig(n_features=28, pose_dim=73, **TINY),
                    tiny_train(genre_level_free=True), DWM23, progress=False)  # fmt: skip


def test_the_genre_prior_leans_the_trained_estimator_by_the_training_songs_shares() -> None:
    seqs = dwm_sequences(4)
    seqs[1].genre = "C"
    seqs[2].genre = "C"  # training songs: C, C, W (the validation song is a W)
    mc = ModelConfig(n_features=28, pose_dim=73, mixtures=2, context=3,
                     genre_input=2, context_means=True, **TINY)  # fmt: skip
    train, val = [seqs[0], seqs[1], seqs[2]], [seqs[3]]
    plain = train_model(train, val, mc, tiny_train(epochs=1), DWM23, progress=False)
    res = train_model(train, val, mc, tiny_train(epochs=1, genre_prior=0.5), DWM23,
                      progress=False)  # fmt: skip
    torch.testing.assert_close(res.model.genre_w, plain.model.genre_w)
    lean = (res.model.genre_b - plain.model.genre_b).numpy()
    np.testing.assert_allclose(lean, 0.5 * np.log([2 / 3, 1 / 3]), atol=1e-6)  # C, W
    with pytest.raises(ConfigError, match="genre_prior needs model.genre_input"):
        train_model(train, val, ModelConfig(n_features=28, pose_dim=73, **TINY),
                    tiny_train(epochs=1, genre_prior=0.5), DWM23, progress=False)  # fmt: skip


def test_the_estimator_is_fit_from_the_frame_genre_fit_from() -> None:
    from livedance.model.sampling import fit_genre_estimator
    from livedance.train.loop import compute_norm, prepare

    seqs = dwm_sequences(4)
    seqs[1].genre = "C"
    mc = ModelConfig(n_features=28, pose_dim=73, mixtures=2, context=3, genre_input=2,
                     context_means=True, context_window=20, context_stds=True,
                     **TINY)  # fmt: skip
    train, val = seqs[:3], seqs[3:]
    # the songs are 60 frames: from the default frame 250 each gives its last frame alone, from
    # frame 5 its frames 5, 15, ... 55
    plain = train_model(train, val, mc, tiny_train(epochs=1), DWM23, progress=False)
    early = train_model(train, val, mc, tiny_train(epochs=1, genre_fit_from=5), DWM23,
                        progress=False)  # fmt: skip
    assert not torch.equal(early.model.genre_w, plain.model.genre_w)
    data = prepare(train, compute_norm(train, DWM23), DWM23, *mc.context_form)
    F, C = mc.n_features, mc.context_dim
    ctx = [d.features[:, F : F + C].numpy() for d in data]
    labels = [0 if d.genre == "C" else 1 for d in data]  # C, W sorted
    for res, skip in ((plain, 250), (early, 5)):
        w, b, mean, std = fit_genre_estimator(ctx, labels, 2, skip=skip)
        np.testing.assert_allclose(res.model.genre_w.numpy(), w, atol=1e-6)
        np.testing.assert_allclose(res.model.genre_mean.numpy(), mean, atol=1e-6)
    assert TrainConfig().genre_fit_from == 250  # as the estimators before stop 31 were fit
    with pytest.raises(ConfigError, match="genre_fit_from needs model.genre_input"):
        train_model(train, val, ModelConfig(n_features=28, pose_dim=73, **TINY),
                    tiny_train(epochs=1, genre_fit_from=100), DWM23, progress=False)  # fmt: skip


def test_fresh_starts_are_the_song_heard_by_an_extractor_started_there(song) -> None:
    from livedance.features import FeatureConfig, extract_file
    from livedance.train.augment import FRESH_S, fresh_starts

    cfg = FeatureConfig()
    names = cfg.names
    streams = fresh_starts(song, 1.0, 32.0, 10.0, cfg)  # from 10 s and 20 s into the song
    assert [len(s) for s in streams] == [int(FRESH_S * cfg.fps)] * 2
    assert fresh_starts(song, 1.0, 19.0, 10.0, cfg) == []  # no 10 s left after 10 s
    whole = extract_file(song, cfg, start=1.0, duration=32.0)  # one stream from the start
    for k, s in zip((250, 500), streams):
        same = whole[k : k + len(s)]
        timbre = [names.index(n) for n in ("mfcc_1", "mfcc_5", "log_rms")]
        # the same music: its timbre and loudness, once the first window has filled ...
        np.testing.assert_allclose(s[5:, timbre], same[5:, timbre], atol=1e-4)
        # ... but the beat tracker and the tempo start again, as a live session's do
        tracker = [names.index(n) for n in ("bpm", "beat_phase_sin")]
        assert np.abs(s[:, tracker] - same[:, tracker]).max() > 0.5


def test_the_estimator_is_also_fit_on_fresh_starts_and_their_copies(song) -> None:
    from livedance.train.loop import compute_norm, fresh_contexts

    seqs = dwm_sequences(3, frames=400)  # 16 s each: a fresh stream from 5 s in
    for s, genre in zip(seqs, "WCW"):
        s.genre, s.audio_path, s.audio_start = genre, song, 1.0
    mc = ModelConfig(n_features=28, pose_dim=73, mixtures=2, context=3, genre_input=2,
                     context_means=True, context_window=40, context_stds=True,
                     **TINY)  # fmt: skip
    norm = compute_norm(seqs, DWM23)
    out = fresh_contexts(seqs, 5.0, (0.8,), norm, mc)
    # a stream a song, and the rarer genre's (the cha-cha's) copy at 0.8 too
    assert [g for _, g in out] == ["W", "C", "C", "W"]
    assert [len(c) for c, _ in out] == [250, 250, 312, 250]  # 10 s; played slower, longer
    assert all(c.shape[1] == mc.context_dim for c, _ in out)
    assert fresh_contexts(seqs, 0.0, (0.8,), norm, mc) == []
    every = fresh_contexts(seqs, 5.0, (0.8,), norm, mc, every_genre=True)  # the waltzes' copies too
    assert [g for _, g in every] == ["W", "W", "C", "C", "W", "W"]
    np.testing.assert_array_equal(every[2][0], out[1][0])
    train, val = seqs[:2], seqs[2:]
    plain = train_model(train, val, mc, tiny_train(epochs=1, genre_fit_from=5), DWM23,
                        progress=False)  # fmt: skip
    fresh = train_model(train, val, mc,
                        tiny_train(epochs=1, genre_fit_from=5, genre_fresh_starts=5.0), DWM23,
                        progress=False)  # fmt: skip
    assert not torch.equal(fresh.model.genre_w, plain.model.genre_w)
    with pytest.raises(ConfigError, match="genre_fresh_starts needs model.genre_input"):
        train_model(train, val, ModelConfig(n_features=28, pose_dim=73, **TINY),
                    tiny_train(epochs=1, genre_fresh_starts=20.0), DWM23, progress=False)  # fmt: skip
