"""models/difference_ceiling.py: what real motion of each genre gives the songs' difference."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from helpers import REPO, load_script

from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL

SCRIPT = REPO / "models" / "difference_ceiling.py"


def _script():
    return load_script("difference_ceiling")


def test_the_pairs_are_classed_by_their_genres_and_weighed_against_the_real_pairs() -> None:
    script = _script()
    genres = ["C", "R", "W", "W"]
    means = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0], [6.0, 9.0]])
    real = script.pair_distances(means)
    assert real[(0, 1)] == 5.0 and real[(2, 3)] == 1.0 and len(real) == 6
    got = {k: 2 * v for k, v in real.items()}
    got[(2, 3)] = 3.0  # the waltzes three times as far apart as their real dances
    assert script.class_ratio(got, real, genres, "WW") == pytest.approx(3.0)
    assert script.class_ratio(got, real, genres, "RW") == pytest.approx(2.0)
    assert script.class_ratio(got, real, genres, "C*") == pytest.approx(2.0)  # C-R, C-W, C-W
    assert np.isnan(script.class_ratio(got, real, ["W", "W", "W", "W"], "RW"))
    assert not script.in_class("C*", "R", "W") and script.in_class("RW", "W", "R")


class _Song:
    """What ``stand_ins`` reads of a sequence: its name, genre, poses and length."""

    def __init__(self, name: str, genre: str, n: int) -> None:
        self.name, self.genre, self.n = name, genre, n
        self.poses = np.full((n, 2, 3), float(n))  # every value the dance's length

    def __len__(self) -> int:
        return self.n


def test_a_stand_in_is_an_excerpt_of_the_songs_length_from_a_dance_of_the_genre_asked() -> None:
    script = _script()
    train = [_Song("c", "C", 40), _Song("r", "R", 50), _Song("w1", "W", 60), _Song("w2", "W", 70)]
    songs = [_Song("s", "R", 20), _Song("t", "W", 80)]
    rng = np.random.default_rng(0)
    for _ in range(5):
        r, w = script.stand_ins(songs, train, "own", rng)
        assert r.shape == (20, 2, 3) and r[0, 0, 0] == 50.0  # the only rumba, cut to the song
        assert len(w) in (60, 70) and w[0, 0, 0] == len(w)  # a waltz shorter than the song: whole
        assert all(p[0, 0, 0] in (60.0, 70.0) for p in script.stand_ins(songs, train, "waltz", rng))
    a = script.stand_ins(songs, train, "any", np.random.default_rng(3))
    b = script.stand_ins(songs, train, "any", np.random.default_rng(3))
    assert [x.tobytes() for x in a] == [x.tobytes() for x in b]  # seeded
    with pytest.raises(script.LivedanceError, match="x: no training dance of its genre"):
        script.stand_ins([_Song("x", "C", 5)], train[1:], "own", rng)


def test_each_kinetic_window_is_named_by_the_genre_heard_on_most_of_its_frames() -> None:
    script = _script()
    fps = 25.0  # windows of 100 frames every 50
    probs = np.zeros((200, 3))
    probs[:120, 0] = 1.0
    probs[120:, 2] = 1.0
    assert script.window_genres(probs, 3, fps).tolist() == [0, 0, 2]  # 70 of 100 frames: 0


def test_the_real_genres_stand_ins_differ_more_than_the_majoritys(dwm_dir) -> None:
    from livedance.eval import harness as ev

    script = _script()
    split, test = ev.load_split(str(dwm_dir), "test")
    test = [ev.clip_sequence(s, 20.0) for s in test]
    train = list(split.train)
    reference = ev.build_reference(train, train[0].skeleton, train[0].fps)
    means = {
        ("test", w): script.stand_in_means(test, train, w, reference, 5) for w in script.STAND_INS
    }
    lines = script.measure_stand_ins({"test": test}, means, reference)
    own, _, waltz = (c.split(";")[0] for c in lines[-1].split(" | ")[1:4])
    assert float(own.split("x")[0]) > 2 * float(waltz.split("x")[0])  # genre is the difference
    assert lines[-1].startswith("| test (6 songs) |") and "at least 1x on" in lines[-1]


@pytest.mark.skipif(not SAMPLING_MODEL.is_file(), reason="shipped model not present")
def test_with_each_songs_genre_set_the_rumba_heard_as_a_waltz_is_danced_further_from_them(
    dwm_dir,
) -> None:
    from livedance.eval import harness as ev
    from livedance.eval import metrics
    from livedance.eval.sampled import memo_generate
    from livedance.model.dancer import load_dancer

    script = _script()
    dancer = load_dancer(SAMPLING_MODEL)
    split, test = ev.load_split(str(dwm_dir), "test")
    test = [ev.clip_sequence(s, 20.0) for s in test]  # DANCE_R_6's opening: heard as a waltz
    train = list(split.train)
    reference = ev.build_reference(train, train[0].skeleton, train[0].fps)
    real_k = [metrics.kinetic_features(s.poses, reference.fps) for s in test]
    lines = script.measure_fixed(dancer, memo_generate(dancer), test, test, train, reference,
                                 real_k, 1, "title")  # fmt: skip
    assert lines[:2] == ["title", ""] and len(lines) == 6
    heard, set_ = ([c.strip() for c in line.strip("|").split("|")] for line in lines[4:])
    assert heard[0] == "the estimator's reading" and set_[0] == "each song's own, set by hand"
    rumba = [float(row[2].split("x")[0]) for row in (heard, set_)]
    assert rumba[1] > rumba[0] + 0.1, rumba
    assert dancer.fixed_genre is None  # given back after the study


@pytest.mark.skipif(not DETERMINISTIC_MODEL.is_file(), reason="paper model not present")
def test_a_model_without_seeds_or_a_bad_count_is_refused_in_one_line(tmp_path) -> None:
    for args, want in (
        ([str(DETERMINISTIC_MODEL)], f"{DETERMINISTIC_MODEL}: not a sampling model"),
        (["--draws", "0"], "--draws 0: give at least 1"),
        ([str(tmp_path / "none.pt")], "none.pt"),
    ):
        r = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                           timeout=300)  # fmt: skip
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("livedance: error: ") and want in lines[0]
