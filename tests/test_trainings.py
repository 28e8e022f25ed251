"""models/trainings.py: a recipe judged over several trainings, each as the eval judges it."""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import pytest
from helpers import REPO, load_script

from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL

SCRIPT = REPO / "models" / "trainings.py"


def _script():
    return load_script("trainings")


def _figs(div: float, genre: float, every: bool) -> dict:
    return {"fid": 1.5, "speed": 1.0, "jerk": 1.3, "div": div, "ratio": 1.01, "genre": genre,
            "every_genre": float(every), "switches": 2.0, "switch_all": 0.0}  # fmt: skip


def test_the_table_pools_the_trainings_seeds_and_names_the_songs_danced_out_of_genre() -> None:
    script = _script()
    held = [SimpleNamespace(name=n, genre=g) for n, g in
            (("DANCE_C_6", "C"), ("DANCE_R_6", "R"), ("DANCE_T_1", "T"))]  # fmt: skip
    a = ("a.pt", [_figs(1.1, 3, True), _figs(0.9, 3, True)], [["C", "R", "W"], ["C", "R", "W"]])
    b = ("b.pt", [_figs(0.8, 2, False)], [["C", "C", "T"]])
    c = ("c.pt", [_figs(1.2, 3, True)], [["C", "R", "W"]])
    lines = script.table([("recipe", [a, b]), ("other", [c])], held)
    assert len(lines) == 2 + 4  # the heading, its rule, two trainings, their pool, another recipe
    row_a, row_b, pool, row_c = (line.split(" | ") for line in lines[2:])
    assert row_c[0] == "| c.pt" and "met on 1" in row_c[4]  # a recipe of one training: no pool
    assert row_a[0] == "| a.pt" and "met on 1" in row_a[4] and row_a[-2] == "2 of 2"
    assert row_a[-1].rstrip(" |") == "none"  # the tango is not a target
    assert row_b[-1].rstrip(" |") == "DANCE_R_6 as cha-cha x1" and row_b[-2] == "0 of 1"
    assert pool[0] == "| recipe: all 2 trainings"
    assert pool[4].startswith("0.93x (0.80-1.10x); met on 1")
    assert pool[-2] == "2 of 3" and pool[6].startswith("2.7 (2.0-3.0)")


@pytest.mark.skipif(not SAMPLING_MODEL.is_file(), reason="shipped model not present")
def test_a_trainings_seed_figures_are_the_evals(dwm_dir) -> None:
    from livedance.eval import genre as G
    from livedance.eval import harness as ev
    from livedance.eval.report import GROUND_TRUTH, MODEL
    from livedance.model.dancer import load_dancer

    script = _script()
    split, test = ev.load_split(str(dwm_dir), "test")
    test = [ev.clip_sequence(s, 15.0) for s in test]
    held = test + [ev.clip_sequence(s, 15.0) for s in split.val]
    sk, fps = split.train[0].skeleton, split.train[0].fps
    reference = ev.build_reference(split.train, sk, fps)
    clf = G.fit([q.poses for q in split.train], [q.genre for q in split.train], sk, fps)
    d = load_dancer(SAMPLING_MODEL)
    figs, labels = script.judge(d, test, held, reference, clf, 2, log=lambda *_: None)
    assert len(figs) == len(labels) == 2
    for k in (0, 1):  # the section's path: the harness's rows and the genre classifier's labels
        rows, _ = ev.evaluate_methods(test, reference, d.feature_config.names,
                                      lambda f, k=k: d.generate(f, seed=k)[0])  # fmt: skip
        assert figs[k]["fid"] == rows[MODEL]["FID_k"] / rows[GROUND_TRUTH]["FID_k"]
        assert figs[k]["div"] == rows[MODEL]["diversity"] / rows[GROUND_TRUTH]["diversity"]
        want = G.classify_dances(clf, [d.generate(s.features, seed=k)[0] for s in held])
        assert labels[k] == want
        assert figs[k]["genre"] == sum(a == s.genre for a, s in zip(want, held))
    assert figs[0] != figs[1]  # two seeds, two dances


@pytest.mark.skipif(not DETERMINISTIC_MODEL.is_file(), reason="paper model not present")
def test_recipes_are_named_and_a_bad_argument_or_model_is_refused_in_one_line(tmp_path) -> None:
    script = _script()
    assert script.parse_recipe("stretched=a.pt,b.pt") == ("stretched", ["a.pt", "b.pt"])
    assert script.parse_recipe("x/a.pt") == ("a.pt", ["x/a.pt"])
    with pytest.raises(script.LivedanceError, match="give a checkpoint"):
        script.parse_recipe("empty=")
    r = subprocess.run([sys.executable, str(SCRIPT), str(DETERMINISTIC_MODEL), "--seeds", "1"],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"livedance: error: {DETERMINISTIC_MODEL}: not a sampling model (its dance has no seeds)"
    ]
    r = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "none.pt")],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 2 and r.stderr.startswith("livedance: error: ") and "none.pt" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
