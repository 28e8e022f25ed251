"""Tests of livedance.model.network: shapes, streaming equals offline, constant state, MSEM, feedback."""

from __future__ import annotations

import pytest
import torch

from livedance.model.network import ARCHS, DanceModel, ModelConfig, masked_mse, speed_error

F, P = 6, 9


def small(arch: str, **kw) -> DanceModel:
    torch.manual_seed(0)
    args = dict(arch=arch, n_features=F, pose_dim=P, hidden=16, lookback=7, kernel=3, cnn_layers=2)
    args.update(kw)
    return DanceModel(ModelConfig(**args)).eval()


@pytest.mark.parametrize("arch", ARCHS)
def test_forward_shapes_and_finite_loss(arch: str) -> None:
    m = small(arch).train()
    f, p = torch.randn(3, 11, F), torch.randn(3, 11, P)
    out, loss = m(f, p, velocity_weight=1.0)
    assert out.shape == (3, 11, P)
    assert loss.ndim == 0 and torch.isfinite(loss)
    loss.backward()
    assert all(q.grad is not None for q in m.parameters() if q.requires_grad)


@pytest.mark.parametrize("arch", ARCHS)
def test_step_by_step_equals_generate(arch: str) -> None:
    m = small(arch)
    feats = torch.randn(40, F)
    whole = m.generate(feats)  # (T, P)
    state = m.init_state()
    stepped = []
    for t in range(len(feats)):
        pose, state = m.step(feats[t], state)
        stepped.append(pose)
    assert whole.shape == (40, P)
    torch.testing.assert_close(torch.stack(stepped), whole, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("arch", ARCHS)
def test_state_size_is_constant(arch: str) -> None:
    m = small(arch)
    state = m.init_state()
    shapes = {k: tuple(v.shape) for k, v in state.items()}
    for _ in range(50):
        _, state = m.step(torch.randn(F), state)
    assert {k: tuple(v.shape) for k, v in state.items()} == shapes


@pytest.mark.parametrize("arch", ARCHS)
def test_batched_step_matches_single_streams(arch: str) -> None:
    m = small(arch)
    feats = torch.randn(2, 12, F)
    both = m.generate(feats)
    for b in range(2):
        torch.testing.assert_close(both[b], m.generate(feats[b]), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("arch", ARCHS)
def test_music_changes_the_dance(arch: str) -> None:
    m = small(arch)
    a = m.generate(torch.randn(20, F))
    b = m.generate(torch.randn(20, F))
    assert (a - b).abs().max() > 1e-4


def test_teacher_forcing_feeds_truth_and_auto_conditioning_feeds_own_output() -> None:
    m = small("lstm-sa")
    f, p = torch.randn(1, 15, F), 100 * torch.randn(1, 15, P)
    free, _ = m(f, p, teacher=torch.zeros(15, dtype=torch.bool))
    torch.testing.assert_close(free[0], m.generate(f[0]))
    forced, _ = m(f, p, teacher=torch.ones(15, dtype=torch.bool))
    assert (forced[0, 1:] - free[0, 1:]).abs().max() > 1e-4
    # Frame 0 never sees a previous pose, so it is the same either way.
    torch.testing.assert_close(forced[0, 0], free[0, 0])


@pytest.mark.parametrize(
    ("pred", "target", "mask", "expected"),
    [
        ([1.0, 2.0, 3.0], [1.0, 2.0, 5.0], None, 4.0 / 3.0),
        ([1.0, 2.0, 3.0], [1.0, 2.0, 5.0], [True, True, False], 0.0),
        ([1.0, 2.0, 3.0], [0.0, 2.0, 5.0], [True, False, True], 2.5),
        ([1.0, 2.0, 3.0], [9.0, 9.0, 9.0], [False, False, False], 0.0),
    ],
)
def test_masked_mse_values(pred, target, mask, expected) -> None:
    m = None if mask is None else torch.tensor(mask)
    got = masked_mse(torch.tensor(pred), torch.tensor(target), m)
    assert float(got) == pytest.approx(expected)


def test_masked_points_contribute_nothing_to_loss_or_gradient() -> None:
    m = small("lstm-sa").train()
    f, p = torch.randn(2, 10, F), torch.randn(2, 10, P)
    mask = torch.rand(2, 10, P) > 0.3
    wild = torch.where(mask, p, torch.full_like(p, 1e6))
    for teacher in (torch.zeros(10, dtype=torch.bool), torch.ones(10, dtype=torch.bool)):
        # Free running: targets only enter the loss. Teacher forcing: undetected points are
        # replaced by the model's own guess, so the garbage never reaches the network either.
        grads = []
        for target in (p, wild):
            m.zero_grad()
            _, loss = m(
                f, target, mask=mask, teacher=teacher, velocity_weight=1.0, speed_weight=1.0
            )
            loss.backward()
            grads.append((loss.item(), [q.grad.clone() for q in m.parameters()]))
        assert grads[0][0] == pytest.approx(grads[1][0], rel=1e-6)
        for ga, gb in zip(grads[0][1], grads[1][1]):
            torch.testing.assert_close(ga, gb)


def test_speed_term_is_zero_for_the_true_motion_and_one_when_frozen() -> None:
    truth = torch.cumsum(torch.randn(2, 20, P), dim=1)
    assert speed_error(truth, truth).item() == pytest.approx(0.0, abs=1e-9)
    frozen = truth[:, :1].expand_as(truth)
    assert speed_error(frozen, truth).item() == pytest.approx(1.0, rel=0.2)


def test_velocity_term_penalises_a_frozen_pose() -> None:
    m = small("lstm")
    f = torch.randn(1, 30, F)
    moving = torch.sin(torch.linspace(0, 12, 30))[None, :, None].repeat(1, 1, P)
    out, plain = m(f, moving)
    _, with_vel = m(f, moving, velocity_weight=1.0)
    assert with_vel.item() > plain.item()
    assert out.shape == (1, 30, P)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"arch": "gru"}, "gru"),
        ({"hidden": 0}, "hidden"),
        ({"arch": "cnn", "lookback": 5, "kernel": 3, "cnn_layers": 3}, "lookback"),
        ({"context_window": 250}, "needs a music context"),
        ({"context": 37, "context_window": 74}, r"exceed its longest lag \(2 \* context = 74\)"),
        ({"context": 37, "context_window": -1}, "context_window must not be negative"),
        ({"context": 37, "context_window": 250, "context_stds": True}, "context_means"),
        ({"context": 37, "context_means": True, "context_stds": True}, "context_stds needs"),
    ],
)
def test_bad_config_names_the_value(kwargs: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        ModelConfig(**kwargs)
