"""models/draw_settings.py: a checkpoint with other draw settings, every tensor unchanged."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from helpers import REPO

from livedance.model import SAMPLING_MODEL
from livedance.model.checkpoint import _torch_load, load_checkpoint
from livedance.model.config import DRAW_PRIORS, DRAW_SETTINGS

SCRIPT = REPO / "models" / "draw_settings.py"
pytestmark = pytest.mark.skipif(not SAMPLING_MODEL.is_file(), reason="shipped model not present")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          cwd=REPO, timeout=120)  # fmt: skip


def test_a_draw_setting_changes_and_nothing_else(tmp_path) -> None:
    from livedance.model.dancer import load_dancer

    out = tmp_path / "g7.pt"
    r = _run(str(SAMPLING_MODEL), str(out), "piece_genre=7", "piece_next=0.5")
    assert r.returncode == 0, r.stderr
    base, new = (
        load_checkpoint(SAMPLING_MODEL, reader="numpy"),
        load_checkpoint(out, reader="numpy"),
    )
    assert (new.config.piece_genre, new.config.piece_next) == (7.0, 0.5)
    assert (base.config.piece_genre, base.config.piece_next) != (7.0, 0.5)
    changed = {k for k, v in new.config.to_dict().items() if base.config.to_dict()[k] != v}
    assert changed == {"piece_genre", "piece_next"}
    assert base.weights.keys() == new.weights.keys()
    for k in base.weights:
        np.testing.assert_array_equal(base.weights[k], new.weights[k])
    raw_base, raw_new = _torch_load(SAMPLING_MODEL), _torch_load(out)
    assert raw_new.keys() == raw_base.keys()
    for name, t in raw_base["norm"].items():
        assert torch.equal(raw_new["norm"][name], t), name
    for key in raw_base.keys() - {"model_args", "state_dict", "norm"}:  # the records, the rig
        assert raw_new[key] == raw_base[key], key
    # and it is danced with them: the same music and seed, another draw
    feats = np.random.default_rng(0).normal(size=(300, base.feature_config.dim)).astype(np.float32)
    a = load_dancer(str(SAMPLING_MODEL)).generate(feats, seed=0)[0]
    b = load_dancer(str(out)).generate(feats, seed=0)[0]
    assert a.shape == b.shape and not np.array_equal(a, b)


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("piece_song=1", "piece_song is 0 in"),  # a prior whose tables training did not build
        ("piece_genre=0", "not turned on or off"),
        ("hidden=64", "is not KEY=VALUE with KEY a draw setting"),
        ("piece_genre", "is not KEY=VALUE"),
        ("piece_genre=lots", "'lots' is not a number"),
        ("piece_pace_tau=0.5", "piece_pace_tau=0.5: "),  # ModelConfig's own check
        ("piece_genre_hold_share=2", "piece_genre_hold_share=2: "),
        ("tempo_gain=2", "tempo_gain must be from 0.8 to 1.25"),
        ("tempo_gain=nan", "tempo_gain must be from 0.8 to 1.25"),
    ],
)
def test_bad_settings_get_one_error_line_and_no_file(tmp_path, item, message) -> None:
    out = tmp_path / "out.pt"
    r = _run(str(SAMPLING_MODEL), str(out), item)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("livedance: error: ") and message in lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_bad_paths_are_named(tmp_path) -> None:
    r = _run(str(tmp_path / "none.pt"), str(tmp_path / "out.pt"), "piece_genre=2")
    assert r.returncode == 2 and "none.pt" in r.stderr and "Traceback" not in r.stderr
    r = _run(str(SAMPLING_MODEL), str(tmp_path / "no" / "out.pt"), "piece_genre=2")
    assert r.returncode == 2 and str(tmp_path / "no") in r.stderr and "Traceback" not in r.stderr
    r = _run(str(SAMPLING_MODEL), str(tmp_path / "out.pt"))
    assert r.returncode == 2 and "livedance: error: give BASE, OUT" in r.stderr


def test_every_draw_setting_is_danced_alike_by_both_steps(tmp_path) -> None:
    """Each setting the script changes is read by the compiled step and the torch step alike."""
    from livedance.model.dancer import Dancer

    new = {"piece_genre": 7.0, "piece_next": 0.5, "piece_pace": 12.0, "piece_pace_tau": 30.0,
           "piece_pace_band": 0.6, "piece_pace_genre": 0.5, "piece_pace_genre_tau": 100.0,
           "piece_genre_hold": 20.0, "piece_genre_hold_tau": 60.0,
           "piece_genre_hold_share": 0.6, "piece_genre_ramp": 3.0,
           "piece_genre_start": 1.5, "piece_next_release": 0.5, "piece_phase": 150.0,
           "piece_phase_member": 750.0, "tempo_follow": 2.0, "tempo_gain": 1.1}  # fmt: skip
    base = load_checkpoint(SAMPLING_MODEL, reader="numpy")
    # every one but the song prior, off in the shipped model (the phase prior acts only while a
    # waltz is heard, which these features may not be: tests/test_phase_prior.py has the two
    # steps alike with it acting)
    assert set(new) | {"piece_song"} == set(DRAW_SETTINGS)
    on = {k: v for k, v in new.items() if k not in DRAW_PRIORS or getattr(base.config, k) > 0}
    assert set(on) == set(new)  # the shipped model has every one of these priors on
    out = tmp_path / "all.pt"
    r = _run(str(SAMPLING_MODEL), str(out), *(f"{k}={v}" for k, v in new.items()))
    assert r.returncode == 0, r.stderr
    feats = np.random.default_rng(1).normal(size=(160, base.feature_config.dim)).astype(np.float32)
    fast, _ = Dancer(load_checkpoint(out, reader="numpy")).generate(feats, seed=2)
    slow, _ = Dancer(load_checkpoint(out), fast=False).generate(feats, seed=2)
    np.testing.assert_allclose(slow, fast, rtol=1e-4, atol=1e-4)
