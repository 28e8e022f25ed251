"""models/switch_study.py: the held-out chains' switches, parts of the stream reset at the change."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from helpers import REPO, load_script

from livedance.model import SAMPLING_MODEL

SCRIPT = REPO / "models" / "switch_study.py"
pytestmark = pytest.mark.skipif(not SAMPLING_MODEL.is_file(), reason="shipped model not present")


def _script():
    return load_script("switch_study")


def test_a_reset_takes_the_named_parts_back_to_a_fresh_streams_and_leaves_the_rest() -> None:
    from livedance.model.dancer import load_dancer

    script = _script()
    d = load_dancer(SAMPLING_MODEL)
    d.reset(0)
    rng = np.random.default_rng(0)
    d.run(rng.normal(size=(300, len(d.feature_config.names))).astype(np.float32) * 0.5)
    fresh = d.fast.init_state()
    before = {k: np.copy(v) for k, v in vars(d.state).items()}
    script.reset_parts(d.state, fresh, ("reading", "context"))
    names = script.part_fields(d.state, ("reading", "context"))
    assert "genre_avg" in names and "ctx_ring" in names and "pace" not in names
    for name, value in vars(d.state).items():
        reset = name in names
        np.testing.assert_array_equal(value, getattr(fresh, name) if reset else before[name])
        if reset and name in ("genre_avg", "ctx_pos"):
            assert not np.array_equal(before[name], value)  # 300 frames had filled them


def test_with_nothing_reset_the_delays_are_the_evals(dwm_dir) -> None:
    from livedance.eval import genre as G
    from livedance.eval import harness as ev
    from livedance.model.dancer import load_dancer

    script = _script()
    delays = script.study(str(SAMPLING_MODEL), str(dwm_dir), 1, (), log=lambda *_: None)
    split, test = ev.load_split(str(dwm_dir), "test")
    sk, fps = split.train[0].skeleton, split.train[0].fps
    clf = G.fit([q.poses for q in split.train], [q.genre for q in split.train], sk, fps)
    d = load_dancer(SAMPLING_MODEL)
    want = G.chain_delays(clf, list(test), G.danced_chains(lambda f: d.generate(f, seed=0)[0]), fps)
    assert delays.shape == (1, 2 * len(want))
    np.testing.assert_array_equal(delays[0, : len(want)], want)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--reset", "context,memory"], "--reset 'context,memory'"),
        (["--seeds", "0"], "--seeds 0"),
        (["--seeds", "ten"], "argument --seeds: invalid int value: 'ten'"),
    ],
)
def test_bad_arguments_get_one_error_line(args: list[str], message: str) -> None:
    r = subprocess.run([sys.executable, str(SCRIPT), str(SAMPLING_MODEL), *args],
                       capture_output=True, text=True, cwd=REPO, timeout=120)  # fmt: skip
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [r.stderr.strip()]
    assert r.stderr.startswith(f"livedance: error: {message}")
