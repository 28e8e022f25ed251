"""Tests of the sampling LSTM-SA: the mixture head, seeded draws, temperature, music context."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import tiny_checkpoint

from livedance.features import FeatureConfig
from livedance.model.dancer import load_dancer
from livedance.model.faststep import FastStep
from livedance.model.network import DanceModel, ModelConfig
from livedance.model.sampling import (
    ContextState,
    Draws,
    context_indices,
    fit_genre_estimator,
    frame_normals,
    genre_prior_bias,
    genre_probabilities,
    music_context,
    sample_mixture,
    stream_key,
    uniforms,
)

SAMPLING = {"mixtures": 3, "context": 4, "context_means": True, "genre_input": 2}


def _model(**kw) -> DanceModel:
    torch.manual_seed(3)
    cfg = ModelConfig(arch="lstm-sa", n_features=28, pose_dim=73, hidden=16, lookback=3, **kw)
    model = DanceModel(cfg).eval()
    with torch.no_grad():  # livelier than the narrow initial mixture, so differences would show
        for p in model.parameters():
            p.mul_(2.0)
        if cfg.genre_input:  # a genre estimator that does something
            model.genre_w.normal_()
            model.genre_b.normal_()
    return model


def _feats(n: int = 90, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 28)).astype(np.float32)


def test_uniforms_are_counter_based_uniform_and_seeded() -> None:
    k = stream_key(7)
    u = uniforms(k, 0, 20000)
    assert u.min() > 0 and u.max() < 1 and abs(u.mean() - 0.5) < 0.01
    np.testing.assert_array_equal(uniforms(k, 100, 50), u[100:150])  # no hidden state
    assert not np.array_equal(uniforms(stream_key(8), 0, 50), u[:50])
    z = frame_normals(k, 3, 5000)
    assert abs(z.mean()) < 0.05 and abs(z.std() - 1) < 0.05
    smooth = Draws(7, 2000, 0.9)
    a, b = smooth.next()[1], smooth.next()[1]
    assert np.corrcoef(a, b)[0, 1] == pytest.approx(0.9, abs=0.03) and abs(b.std() - 1) < 0.05


def test_sample_mixture_temperature_zero_is_the_likeliest_mean() -> None:
    K, P = 2, 3
    params = np.array([0.0, 2.0] + [1, 1, 1, 5, 5, 5] + [0.0] * 6, np.float32)
    prev = np.zeros(P, np.float32)
    np.testing.assert_array_equal(sample_mixture(params, prev, K, 0.0, 0.1, np.ones(P)), [5] * 3)
    # temperature 1: u picks the component from the cumulative weights, z scales by exp(0)
    w0 = 1 / (1 + np.exp(2.0))
    out = sample_mixture(params, prev, K, 1.0, w0 / 2, np.ones(P))
    np.testing.assert_allclose(out, [2, 2, 2])
    out = sample_mixture(params, prev, K, 0.5, 0.99, np.ones(P))
    np.testing.assert_allclose(out, [5.5] * 3)


def test_context_reference_equals_the_streaming_state_and_is_bounded() -> None:
    ch = context_indices(FeatureConfig().names)
    x = _feats(300)
    x[:, ch[0]] = np.sin(np.arange(300) * 2 * np.pi / 12)  # a period of 12 frames
    c = music_context(x, ch, 8)
    st = ContextState(ch, 8, 28)
    np.testing.assert_array_equal(np.stack([st.update(f) for f in x]), c)
    assert c.shape == (300, 16 + 28) and np.abs(c[:, :16]).max() <= 1.0 + 1e-6
    assert c[-1, 5] > 0.8 and c[-1, 2] < -0.8  # lag 12 in phase, lag 6 in anti-phase
    a = np.exp(-1 / 100)  # then every feature's exponentially weighted mean
    np.testing.assert_allclose(c[-1, 16:], (1 - a) * (a ** np.arange(299, -1, -1)) @ x, rtol=1e-5)


def test_a_window_context_is_the_last_frames_summaries_and_the_kernel_s_too() -> None:
    from livedance.model.kernel import _context_window

    ch = context_indices(FeatureConfig().names)
    x = _feats(300, 4)
    x[:, ch[0]] = np.sin(np.arange(300) * 2 * np.pi / 12)  # a period of 12 frames
    W, lags = 40, 2 * np.arange(1, 9)
    c = music_context(x, ch, 8, True, W, True)
    assert c.shape == (300, 16 + 56)
    for t in (0, 5, 20, 39, 40, 41, 299):  # from a fresh stream, through the window filling up
        w = x[max(0, t - W + 1) : t + 1].astype(np.float64)
        m, v = w[:, ch].mean(0), w[:, ch].var(0)
        want = [
            ((w[L:, k] * w[:-L, k]).mean() - m[i] ** 2) / (v[i] + 1e-3) if L < len(w) else 0.0
            for i, k in enumerate(ch)
            for L in lags
        ]
        want = np.concatenate([want, w.mean(0), w.std(0)])
        np.testing.assert_allclose(c[t], want, rtol=1e-4, atol=1e-4)
    assert c[-1, 5] > 0.5 and c[-1, 2] < -0.5  # lag 12 in phase, lag 6 in anti-phase
    st = ContextState(ch, 8, 28, W, True)
    k = (np.zeros(2), np.zeros(2), np.zeros((2, 8)), np.zeros((2, W + 1)), np.zeros(2, np.int64))
    fk = (np.zeros((28, W + 1)), np.zeros(28), np.zeros(28))
    out = np.zeros(16 + 56, np.float32)
    for f in x:  # the compiled step's context, frame by frame, against the reference
        _context_window(f, ch, lags, W, k[0], k[1], k[2], k[3], k[4], fk[0], fk[1], fk[2], out)
        np.testing.assert_allclose(out, st.update(f), rtol=1e-5, atol=1e-5)
    long = np.random.default_rng(5).normal(size=(60000, 28)).astype(np.float32) * 3 + 20
    for f in long:  # 40 minutes far off zero: the running sums do not drift from the window's
        _context_window(f, ch, lags, W, k[0], k[1], k[2], k[3], k[4], fk[0], fk[1], fk[2], out)
    w = long[-W:].astype(np.float64)
    np.testing.assert_allclose(out[16 : 16 + 28], w.mean(0), rtol=1e-6)
    np.testing.assert_allclose(out[16 + 28 :], w.std(0), rtol=1e-4)
    m, v = w[:, ch[1]].mean(), w[:, ch[1]].var()
    want = ((w[6:, ch[1]] * w[:-6, ch[1]]).mean() - m * m) / (v + 1e-3)
    assert out[8 + 2] == pytest.approx(want, abs=1e-3)  # channel 1, lag 6
    means = music_context(x, ch, 8, True, W)  # the spread is optional
    np.testing.assert_array_equal(means, c[:, : 16 + 28])
    with pytest.raises(ValueError, match="must exceed the lag 16"):
        ContextState(ch, 8, 28, 16)


def test_the_config_knows_where_each_part_of_the_context_lies() -> None:
    ch = context_indices(FeatureConfig().names)
    x = _feats(60, 4)
    for means, window, stds in ((False, 0, False), (True, 0, False), (True, 30, False),
                                (True, 30, True)):  # fmt: skip
        cfg = ModelConfig(n_features=28, pose_dim=73, context=8, context_means=means,
                          context_window=window, context_stds=stds)  # fmt: skip
        parts = cfg.context_parts
        c = music_context(x, ch, *cfg.context_form)
        assert c.shape[1] == cfg.context_dim == parts["stds"].stop
        assert parts["autocorrelations"] == slice(0, 16)  # 2 channels x 8 lags
        assert parts["means"] == slice(16, 16 + 28 if means else 16)
        assert parts["stds"] == slice(parts["means"].stop, parts["means"].stop + 28 * stds)
        last = x[-window:] if window else None
        if window:  # the window's own summaries, where the config says they are
            np.testing.assert_allclose(c[-1, parts["means"]], last.mean(0), rtol=1e-4, atol=1e-5)
        if stds:
            np.testing.assert_allclose(c[-1, parts["stds"]], last.std(0), rtol=1e-4, atol=1e-5)
    off = ModelConfig(n_features=28, pose_dim=73).context_parts
    assert off["stds"].stop == 0 and ModelConfig(n_features=28, pose_dim=73).context_dim == 0


@pytest.mark.parametrize(
    ("change", "rho", "to_decoder", "window"),
    [
        (False, 0.0, False, 0),
        (True, 0.0, False, 0),
        (False, 0.9, False, 0),
        (False, 0.0, True, 0),
        (False, 0.0, False, 30),  # the context over the last 30 frames, with the spreads
    ],
)
def test_fast_sampling_step_equals_the_torch_step_with_the_same_draws(
    change, rho, to_decoder, window
) -> None:
    form = {"context_window": window, "context_stds": bool(window)}
    model = _model(
        **SAMPLING, **form, mixture_change=change, draw_smoothing=rho, genre_to_decoder=to_decoder
    )
    feats = _feats()
    fs = FastStep(model)
    st = fs.init_state()
    st.seed(11)
    out = fs.run(feats, st)
    draws = Draws(11, 73, model.config.draw_smoothing)
    ctx = ContextState(
        context_indices(FeatureConfig().names), SAMPLING["context"], 28, window, bool(window)
    )
    s = model.init_state(1)
    ref = []
    for f in feats:
        x = torch.from_numpy(np.concatenate([f, ctx.update(f)]))
        y, s = model.step(x, s, draws=draws.next())
        ref.append(y.numpy())
    np.testing.assert_allclose(out, np.stack(ref), rtol=1e-4, atol=1e-4)
    assert np.abs(np.diff(out, axis=0)).mean() > 1e-2


def test_same_seed_same_dance_bit_for_bit_other_seed_other_dance(tmp_path: Path) -> None:
    d = load_dancer(tiny_checkpoint(tmp_path / "m.pt", model_args=SAMPLING))
    assert d.samples
    feats = _feats(120) * 5
    a, ra = d.generate(feats, seed=4)
    b, rb = d.generate(feats, seed=4)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ra, rb)
    c, _ = d.generate(feats, seed=5)
    assert np.abs(c - a).mean() > 1e-4
    d.reset(4)  # stepping live gives the same dance as generate, bit for bit
    np.testing.assert_array_equal(np.stack([d.step(f)[0] for f in feats]), a)
    halves = np.concatenate([d.generate(feats[:50], seed=4)[0], d.run(feats[50:])[0]])
    np.testing.assert_array_equal(halves, a)


def test_fast_and_torch_dancers_agree(tmp_path: Path) -> None:
    path = tiny_checkpoint(tmp_path / "m.pt", model_args=SAMPLING)
    feats = _feats(80) * 5
    a, _ = load_dancer(path).generate(feats, seed=2)
    b, _ = load_dancer(path, fast=False).generate(feats, seed=2)
    np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-3)  # float rounding, integrated


def test_temperature_changes_between_frames_and_zero_is_deterministic(tmp_path: Path) -> None:
    d = load_dancer(tiny_checkpoint(tmp_path / "m.pt", model_args=SAMPLING))
    feats = _feats(60) * 5
    d.temperature = 0.0
    cold_a, _ = d.generate(feats, seed=1)
    cold_b, _ = d.generate(feats, seed=2)
    np.testing.assert_array_equal(cold_a, cold_b)  # no randomness left
    d.temperature = 1.0
    d.reset(1)
    first = np.stack([d.step(f)[0] for f in feats[:30]])
    d.temperature = 0.0  # a performer turns it down mid-stream
    rest = np.stack([d.step(f)[0] for f in feats[30:]])
    assert d.temperature == 0.0 and np.isfinite(rest).all()
    d.temperature = 1.0
    np.testing.assert_array_equal(first, d.generate(feats[:30], seed=1)[0])
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="temperature"):
            d.temperature = bad


def test_mixture_forward_loss_is_a_likelihood_and_trains() -> None:
    torch.manual_seed(0)
    cfg = ModelConfig(arch="lstm-sa", n_features=4, pose_dim=5, hidden=16, lookback=3,
                      mixtures=2, genres=3)  # fmt: skip
    model = DanceModel(cfg).train()
    f = torch.randn(4, 12, 4)
    p = torch.cumsum(0.1 * torch.randn(4, 12, 5), dim=1)
    g = torch.tensor([0, 1, 2, 1])
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        out, loss = model(f, p, genre=g, genre_weight=0.5)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert out.shape == (4, 12, 5) and np.isfinite(losses).all()
    assert losses[-1] < losses[0] - 0.5


def test_deterministic_checkpoints_ignore_seed_and_temperature(tmp_path: Path) -> None:
    d = load_dancer(tiny_checkpoint(tmp_path / "m.pt"))
    assert not d.samples
    feats = _feats(40) * 5
    a, _ = d.generate(feats, seed=1)
    d.temperature = 0.3
    b, _ = d.generate(feats, seed=9)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kw", [{"mixtures": -1}, {"context": -2}, {"arch": "cnn", "mixtures": 2}])
def test_bad_sampling_config_names_the_value(kw: dict) -> None:
    with pytest.raises(ValueError):
        ModelConfig(**kw)


@pytest.mark.parametrize("rho", [0.0, 0.8])
def test_feedback_noise_sampling_fast_equals_torch_and_output_is_clean(rho: float) -> None:
    model = _model(context=2, feedback_noise=0.1, draw_smoothing=rho)
    feats = _feats(60)
    fs = FastStep(model)
    st = fs.init_state()
    st.seed(4)
    out = fs.run(feats, st)
    draws = Draws(4, 73, rho)
    ctx = ContextState(context_indices(FeatureConfig().names), 2, 0)
    s = model.init_state(1)
    ref = []
    for f in feats:
        x = torch.from_numpy(np.concatenate([f, ctx.update(f)]))
        y, s = model.step(x, s, draws=draws.next())
        ref.append(y[0].numpy() if y.dim() == 2 else y.numpy())
    np.testing.assert_allclose(out, np.stack(ref), rtol=1e-4, atol=1e-4)
    cold = fs.init_state()
    cold.temperature[0] = 0.0
    plain = FastStep(_model(context=2)).run(feats, FastStep(_model(context=2)).init_state())
    np.testing.assert_allclose(fs.run(feats, cold), plain, rtol=1e-5, atol=1e-5)
    assert np.abs(out - plain).mean() > 1e-3  # the noise on the feedback changes the dance


def test_music_genre_is_what_the_step_reads(tmp_path: Path) -> None:
    path = tiny_checkpoint(tmp_path / "m.pt", model_args=SAMPLING)
    ck = torch.load(path, weights_only=False)
    gen = torch.Generator().manual_seed(1)
    for name in ("genre_w", "genre_b", "genre_mean"):  # an estimator that does something
        ck["state_dict"][name].normal_(generator=gen)
    torch.save(ck, path)
    d = load_dancer(path, fast=False)
    read = []
    step = d.model._genre_p
    d.model._genre_p = lambda music: read.append(step(music)) or read[-1]
    feats = _feats(70) * 5
    heard = d.music_genre(feats)
    d.generate(feats, seed=0)
    assert heard.shape == (70, 2) and heard.dtype == np.float32
    np.testing.assert_allclose(heard, torch.cat(read).numpy(), rtol=1e-5, atol=1e-6)
    assert heard[:, 0].std() > 0.01  # the reading changes with the music
    with pytest.raises(ValueError, match="genre_input"):
        load_dancer(tiny_checkpoint(tmp_path / "n.pt")).music_genre(feats)


def test_the_genre_prior_leans_the_balanced_estimator_towards_the_commoner_genre() -> None:
    rng = np.random.default_rng(0)
    # three songs of genre 1 and one of genre 0, whose contexts overlap: a balanced fit is torn
    contexts = [rng.normal(0.3 * (g == 1), 1.0, (400, 5)) for g in (0, 1, 1, 1)]
    labels = [0, 1, 1, 1]
    bias = genre_prior_bias(labels, 2, 0.5)
    np.testing.assert_allclose(bias, 0.5 * np.log([0.25, 0.75]))
    assert not genre_prior_bias(labels, 2, 0.0).any()
    plain = fit_genre_estimator(contexts, labels, 2)
    leaned = fit_genre_estimator(contexts, labels, 2, prior=bias)
    for a, b in zip(plain[:1] + plain[2:], leaned[:1] + leaned[2:]):  # the weights are the same
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(leaned[1] - plain[1], bias, atol=1e-6)  # the bias is leaned
    x = np.concatenate(contexts[:1]).astype(np.float32)
    p0, p1 = genre_probabilities(x, *plain)[:, 1], genre_probabilities(x, *leaned)[:, 1]
    assert (p1 > p0).all() and p1.mean() > p0.mean() + 0.05  # the commoner genre, more often
    with pytest.raises(ValueError, match="at least one song"):
        genre_prior_bias([1, 1], 2, 0.5)
