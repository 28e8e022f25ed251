"""Tests of livedance.model.faststep: the compiled step is the PyTorch network, frame for frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from livedance.model import DEFAULT_MODEL, DETERMINISTIC_MODEL
from livedance.model.dancer import load_dancer
from livedance.model.faststep import FAST_ARCHS, FastStep, fast_step_for
from livedance.model.network import DanceModel, ModelConfig


@pytest.mark.parametrize("arch", FAST_ARCHS)
@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"residual": True, "pose_to_decoder": False},
        {"hidden": 16, "lookback": 3},
        {"enc_layers": 1, "dec_layers": 2, "hidden": 12, "lookback": 1},
    ],
)
def test_fast_step_equals_the_torch_model(arch: str, variant: dict) -> None:
    torch.manual_seed(3)
    model = DanceModel(ModelConfig(arch=arch, n_features=28, pose_dim=73, **variant)).eval()
    with torch.no_grad():  # livelier weights than the default init, so differences would show
        for p in model.parameters():
            p.mul_(2.0)
    feats = torch.randn(120, 28)
    ref = model.generate(feats).numpy()  # (T, P)
    fs = FastStep(model)
    st = fs.init_state()
    out = np.stack([fs.step(f, st) for f in feats.numpy()])
    assert out.dtype == np.float32 and out.shape == ref.shape
    # float32 rounding only; a residual model integrates it, so scale with the magnitude
    np.testing.assert_allclose(out, ref, rtol=1e-4, atol=2e-5 + 1e-5 * np.abs(ref).max())
    assert np.abs(np.diff(out, axis=0)).mean() > 1e-3  # the poses do change


@pytest.mark.parametrize("arch", FAST_ARCHS)
def test_run_over_many_frames_is_stepping_frame_by_frame(arch: str) -> None:
    torch.manual_seed(5)
    fs = FastStep(DanceModel(ModelConfig(arch=arch, n_features=28, pose_dim=73, lookback=4)))
    feats = np.random.default_rng(2).normal(size=(60, 28)).astype(np.float32)
    a, b = fs.init_state(), fs.init_state()
    whole = fs.run(feats, a)
    stepped = np.stack([fs.step(f, b) for f in feats])
    np.testing.assert_array_equal(whole, stepped)  # one compiled path, bit for bit
    for name in ("enc_h", "enc_c", "dec_h", "dec_c", "prev", "window", "qkv", "r", "pos"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # a state carries on: the second half after the first equals the whole
    c = fs.init_state()
    halves = np.concatenate([fs.run(feats[:25], c), fs.run(feats[25:], c)])
    np.testing.assert_array_equal(halves, whole)
    # any dtype and memory layout of the frames is accepted
    f64 = np.asfortranarray(feats.astype(np.float64))
    np.testing.assert_allclose(fs.run(f64, fs.init_state()), whole, rtol=1e-6, atol=1e-6)


def test_state_is_fixed_size_and_other_archs_have_no_fast_step() -> None:
    model = DanceModel(ModelConfig(arch="lstm-sa", lookback=5)).eval()
    fs = FastStep(model)
    st = fs.init_state()
    for f in np.random.default_rng(0).normal(size=(40, 28)).astype(np.float32):
        fs.step(f, st)
    assert st.window.shape == (5, 128) and st.qkv.shape == (5, 3 * 128) and 0 <= st.pos < 5
    for arch in ("sa", "cnn"):
        assert fast_step_for(DanceModel(ModelConfig(arch=arch))) is None
        with pytest.raises(ValueError, match=arch):
            FastStep(DanceModel(ModelConfig(arch=arch)))


@pytest.mark.parametrize("path", [DEFAULT_MODEL, DETERMINISTIC_MODEL], ids=["default", "paper"])
def test_shipped_dancer_fast_and_torch_paths_agree(path) -> None:
    feats = np.random.default_rng(1).normal(size=(150, 28)).astype(np.float32)
    fast = load_dancer(path)
    slow = load_dancer(path, fast=False)
    assert fast.fast is not None and slow.fast is None
    a, ra = fast.generate(feats)
    b, rb = slow.generate(feats)
    np.testing.assert_allclose(a, b, atol=1e-4)
    np.testing.assert_allclose(ra, rb, atol=1e-4)
    fast.reset()
    stepped = np.stack([fast.step(f)[0] for f in feats])
    np.testing.assert_array_equal(stepped, a)  # live steps and generate: one code path


@pytest.mark.parametrize("arch", FAST_ARCHS)
@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"pose_to_decoder": False, "enc_layers": 1, "dec_layers": 2},
        {"mixtures": 2, "context": 2, "context_means": True, "genre_input": 3, "genres": 4},
        {"context": 2, "genre_input": 3, "genre_to_decoder": True},
        {"pieces": 5, "piece_length": 3},
        {"pieces": 5, "piece_length": 3, "piece_fade": 8.0},
        {"pieces": 5, "piece_length": 3, "piece_members": 2},
    ],
)
def test_weight_shapes_are_the_networks_state_dict(arch: str, variant: dict) -> None:
    from livedance.model.faststep import weight_shapes

    cfg = ModelConfig(arch=arch, n_features=28, pose_dim=73, hidden=8, lookback=3, **variant)
    want = {k: tuple(v.shape) for k, v in DanceModel(cfg).state_dict().items()}
    assert weight_shapes(cfg) == want


def test_fast_step_from_arrays_equals_from_the_model() -> None:
    torch.manual_seed(4)
    model = DanceModel(ModelConfig(arch="lstm-sa", n_features=28, pose_dim=73, hidden=8)).eval()
    arrays = {k: v.numpy().copy() for k, v in model.state_dict().items()}  # float32, as read
    feats = np.random.default_rng(3).normal(size=(50, 28)).astype(np.float32)
    a, b = FastStep(model), FastStep(model.config, arrays)
    np.testing.assert_array_equal(a.run(feats, a.init_state()), b.run(feats, b.init_state()))
