"""The phase prior (``ModelConfig.piece_phase``): each codebook row's place in its dance's bar,
and a draw that goes on in the bar ("The dance's tempo (stop 35)" in models/README.md)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from helpers import REPO

from livedance.model.network import ModelConfig
from livedance.model.pieces import (
    fit_pieces,
    pace_weights,
    peak_per_minute,
    phase_costs,
    piece_phases,
    piece_windows,
    repeat_phase,
    window_sources,
)
from livedance.model.poses import pose_channel_names
from livedance.skeleton import DWM23
from tests.test_pieces import P, both_steps, genre_piece_model

FPS = 25.0


def test_peak_per_minute_finds_the_strongest_repeat_within_its_band() -> None:
    t = np.arange(1500) / FPS
    x = np.sin(2 * np.pi * 29.4 / 60 * t) + 3.0 * np.sin(2 * np.pi * 90.0 / 60 * t) + 5.0
    assert peak_per_minute(x, FPS, 20, 40) == pytest.approx(29.4, abs=0.1)
    assert peak_per_minute(x, FPS, 10, 120) == pytest.approx(90.0, abs=0.1)
    with pytest.raises(ValueError, match="low < high"):
        peak_per_minute(x, FPS, 40, 20)
    with pytest.raises(ValueError, match="no frequency"):
        peak_per_minute(x[:4], FPS, 20.0, 20.5, pad=1)


def test_each_codebook_row_knows_its_training_window() -> None:
    rng = np.random.default_rng(0)
    poses = [rng.normal(size=(n, 5)).astype(np.float32) for n in (40, 7, 60)]
    masks = [np.ones((len(p), 5), bool) for p in poses]
    masks[2][20, 1] = False  # a frame not fully known: no window through it
    book, index = fit_pieces(poses, masks, 8, 4, members=3, return_index=True)
    windows = piece_windows(poses, masks, 4)
    np.testing.assert_array_equal(book, windows[index])
    src = window_sources(masks, 4)
    # 36 windows of 5 frames in 40, 3 in 7, and 56 - 5 in 60 (none through frame 20)
    assert np.bincount(src[:, 0]).tolist() == [36, 3, 51] and len(windows) == 90
    for (i, t), w in zip(src, windows):
        np.testing.assert_array_equal(poses[i][t : t + 5], w)
    np.testing.assert_array_equal(fit_pieces(poses, masks, 8, 4, members=3), book)


def _steady_dance(frames: int = 1500, period: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """Normalised channels of a dancer whose every joint moves along x with a speed that repeats
    every ``period`` frames, and the pace weights that read them (std 1, no root)."""
    names = pose_channel_names(DWM23)
    t = np.arange(frames)
    step = 0.02 * (1.0 + 0.6 * np.sin(2 * np.pi * t / period))
    x = np.zeros((frames, len(names)), np.float32)
    xs = [i for i, n in enumerate(names) if n.endswith(".x") and not n.startswith("root_")]
    x[:, xs] = np.cumsum(step)[:, None]
    w = pace_weights(names, np.zeros(len(names)), np.ones(len(names)))
    return x, w


@pytest.mark.parametrize("waltz", [True, False])
def test_a_rows_phase_goes_on_through_its_dances_bar(waltz) -> None:
    x, w = _steady_dance()
    mask = np.ones(x.shape, bool)
    index = np.array([0, 37, 500, 1234])
    table = piece_phases(index, [x], [mask], [waltz], w, FPS, 10)
    assert table.shape == (4, 4) and table.dtype == np.float32
    np.testing.assert_allclose(np.hypot(table[:, 0], table[:, 1]), 1.0, atol=1e-6)
    start, end = np.arctan2(table[:, 1], table[:, 0]), np.arctan2(table[:, 3], table[:, 2])
    ahead = np.angle(np.exp(1j * (end - start)))[1:]  # the first row sits at the filter's edge
    np.testing.assert_allclose(ahead, 2 * np.pi * 10 / 50.0, atol=0.05)  # 10 frames of 50
    rows = np.array([[t, t + 10] for t in (37, 500, 1234)])
    phase = repeat_phase(np.abs(np.diff(x[:, 0], prepend=0)), FPS, (20.0, 40.0))
    ref = np.angle(np.exp(1j * (phase[rows[:, 0]] - start[1:])))
    assert np.abs(ref - ref[0]).max() < 0.05  # the pace's phase, to a constant


def test_the_cost_is_how_far_a_row_starts_from_where_the_last_ended() -> None:
    ends = np.array([0.3, 0.3, 0.3, 0.3])
    starts = ends + np.array([0.0, np.pi / 2, np.pi, -np.pi / 2])
    table = np.stack([np.cos(starts), np.sin(starts), np.cos(ends), np.sin(ends)], 1)
    np.testing.assert_allclose(phase_costs(table, 0), [0.0, 1.0, 2.0, 1.0], atol=1e-6)
    model = genre_piece_model(0.0, pace=5.0, pace_genre=1.0, phase=2.0)
    table = model.piece_phase.numpy()
    reading = torch.tensor([[0.1, 0.5, 0.2], [0.1, 0.5, 0.2], [0.0, 0.1, 0.6], [0.5, 0.1, 0.2]])
    got = model._phase_cost(torch.tensor([5, -1, 0, 5]), reading).numpy()
    np.testing.assert_array_equal(got[0], phase_costs(table, 5))
    np.testing.assert_array_equal(got[1], np.zeros(12))  # before the first draw: no prior
    np.testing.assert_array_equal(got[2], phase_costs(table, 0))
    np.testing.assert_array_equal(got[3], np.zeros(12))  # a genre without a bar is read


def test_the_phase_prior_lowers_each_piece_by_its_nearest_members_cost() -> None:
    model = genre_piece_model(0.0, pace=5.0, pace_genre=1.0, phase=3.0)
    off = genre_piece_model(0.0, pace=5.0, pace_genre=1.0)
    state = model.init_state(2)
    state["piece"] = torch.tensor([7, -1])
    new = dict(state, genre_avg=torch.tensor([[0.1, 0.2, 0.6], [0.1, 0.2, 0.6]]))
    y = torch.randn(2, 6)
    music, genre_p = torch.zeros(2, 1), torch.full((2, 3), 1 / 3)
    got = model._priors(y, music, genre_p, state, new) - off._priors(y, music, genre_p, state, new)
    cost = phase_costs(model.piece_phase.numpy(), 7).reshape(6, 2).min(1)
    np.testing.assert_allclose(got[0].numpy(), -3.0 * cost, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(got[1].numpy(), np.zeros(6))
    with pytest.raises(ValueError, match="piece_phase needs"):
        ModelConfig(piece_phase=1.0)
    with pytest.raises(ValueError, match="piece_phase needs"):
        ModelConfig(pieces=4, piece_phase=1.0)  # no steady genre reading to gate it
    with pytest.raises(ValueError, match="piece_phase_member needs"):
        ModelConfig(pieces=4, piece_phase_member=1.0)
    with pytest.raises(ValueError, match="must not be"):
        ModelConfig(pieces=4, piece_phase=-1.0)


@pytest.mark.parametrize("temperature", [1.0, 0.0])
def test_the_compiled_step_keeps_the_bar_as_the_torch_step(temperature) -> None:
    feats = np.random.default_rng(1).normal(size=(90, 28)).astype(np.float32)
    outs = {}
    for phase, member in ((0.0, 0.0), (4.0, 0.0), (4.0, 1000.0)):
        model = genre_piece_model(2.0, next=1.5, pace=5.0, pace_genre=1.0, phase=phase,
                                  phase_member=member)  # fmt: skip
        with torch.no_grad():  # livelier logits than the initial ones, so that the draws vary
            model.head.weight.mul_(5.0)
        out, st, ref, s = both_steps(model, feats, temperature)
        np.testing.assert_allclose(out, ref, rtol=1e-4, atol=1e-4)
        assert int(st.piece[0]) == int(s["piece"][0])
        outs[phase, member] = out
    assert not np.array_equal(outs[0.0, 0.0], outs[4.0, 0.0])  # the prior changes the pieces
    assert not np.array_equal(outs[4.0, 0.0], outs[4.0, 1000.0])  # ... and the members


def test_the_phase_prior_acts_in_the_live_step_only() -> None:
    """Training plays the pieces without it: the same loss and frames, bit for bit."""
    x = torch.randn(2, 12, 28 + genre_piece_model(0.0).config.context_dim)
    target = torch.randn(2, 12, P)
    runs = []
    for phase, member in ((0.0, 0.0), (5.0, 50.0)):
        model = genre_piece_model(1.0, pace=5.0, pace_genre=1.0, phase=phase, phase_member=member)
        labels = model.piece_labels(target)
        runs.append(model(x, target, labels=labels))
    assert torch.equal(runs[0][0], runs[1][0]) and torch.equal(runs[0][1], runs[1][1])


def test_phase_table_refuses_bad_input_with_one_line() -> None:
    script = str(REPO / "models" / "phase_table.py")
    for args in (["a.pt"], ["a.pt", "b.pt", "piece_phase=0"], ["a.pt", "b.pt", "phase=1"]):
        r = subprocess.run([sys.executable, script, *args], capture_output=True, text=True)
        assert r.returncode == 2 and r.stderr.startswith("livedance: error:"), r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_training_builds_the_table() -> None:
    """Where each row starts and ends in its bar (that training leaves every weight as it was
    with it on: tests/test_pieces.py, with the other priors)."""
    from livedance.train.loop import train_model
    from tests.test_train import dwm_sequences, tiny_train

    seqs = dwm_sequences(4, frames=80)
    mc = ModelConfig(n_features=28, pose_dim=P, hidden=8, lookback=3, pieces=6, piece_length=4,
                     piece_fade=10.0, piece_members=2, context=4, context_means=True,
                     genre_input=1, piece_pace=1.0, piece_pace_genre=1.0, piece_phase=2.0)  # fmt: skip
    cfg = tiny_train(epochs=1, velocity_weight=0.0, speed_weight=0.0, free_frames=0)
    model = train_model(seqs[:2], seqs[2:], mc, cfg, DWM23, progress=False).model
    assert model.phase_genres.tolist() == [1.0]  # the data's one genre, the waltz, has a bar
    table = model.piece_phase.numpy()
    assert table.shape == (12, 4)
    np.testing.assert_allclose(np.hypot(table[:, 0], table[:, 1]), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.hypot(table[:, 2], table[:, 3]), 1.0, atol=1e-6)
    assert len(np.unique(table.round(4), axis=0)) > 2  # rows at many places of their bars
