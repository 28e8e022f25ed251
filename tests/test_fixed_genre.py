"""The music's genre set by hand (``Dancer.fixed_genre``, ``--genre``, ``/livedance/control/genre``):
the estimator names that genre on every frame, and everything that reads it follows."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import one_error_line, run_cli, write_wav

from livedance.data.dwm import genre_code
from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL

needs_model = pytest.mark.skipif(not SAMPLING_MODEL.is_file(), reason="shipped model not present")


@pytest.fixture(scope="module")
def opening(dwm_dir):
    """The first 30 s of the held-out fast rumba DANCE_R_6, whose quiet opening the shipped
    model's estimator hears as a waltz."""
    from livedance.eval import harness as ev

    _, test = ev.load_split(str(dwm_dir), "test")
    return ev.clip_sequence(next(s for s in test if s.name == "DANCE_R_6"), 30.0)


def test_a_genre_is_named_by_its_name_or_code_and_anything_else_is_refused() -> None:
    assert [genre_code(t) for t in ("rumba", "Cha-Cha", "w", " TANGO ", "auto")] == [
        "R", "C", "W", "T", None,
    ]  # fmt: skip
    with pytest.raises(ValueError, match=r"'salsa' is not a genre \(auto, cha-cha, rumba"):
        genre_code("salsa")


@needs_model
def test_the_genre_set_by_hand_is_heard_on_every_frame_and_unset_gives_the_dance_back(
    opening,
) -> None:
    from livedance.model.dancer import load_dancer

    d = load_dancer(SAMPLING_MODEL)
    f = opening.features
    rumba = d.genres.index("R")
    heard = d.music_genre(f).argmax(1)
    assert (heard != rumba).mean() > 0.5  # as the estimator hears it: mostly a waltz
    plain = d.generate(f, seed=1)[0]
    assert d.genre_heard[0] != rumba
    d.fixed_genre = "R"
    assert (d.music_genre(f).argmax(1) == rumba).all()
    set_ = d.generate(f, seed=1)[0]  # generate resets: the genre is kept
    assert d.fixed_genre == "R" and d.genre_heard == (rumba, pytest.approx(1.0, abs=0.1))
    assert set_.shape == plain.shape and np.isfinite(set_).all()
    assert not np.allclose(set_, plain)  # danced as a rumba, not a waltz
    np.testing.assert_array_equal(d.generate(f, seed=1)[0], set_)  # seeded as before
    d.fixed_genre = None
    np.testing.assert_array_equal(d.music_genre(f).argmax(1), heard)
    np.testing.assert_array_equal(d.generate(f, seed=1)[0], plain)  # bit for bit
    with pytest.raises(ValueError, match=r"genre 'X' is not one of the model's \(C, R, T, W\)"):
        d.fixed_genre = "X"
    assert d.fixed_genre is None


@needs_model
def test_set_between_two_frames_live_it_is_what_an_offline_run_set_there_gives(opening) -> None:
    from livedance.model.checkpoint import load_checkpoint
    from livedance.model.dancer import Dancer, load_dancer

    f = opening.features[:300]
    live = load_dancer(SAMPLING_MODEL)
    live.reset(2)
    steps = []
    for k, row in enumerate(f):
        if k == 100:
            live.fixed_genre = "C"
        steps.append(live.step(row)[0])
    offline = load_dancer(SAMPLING_MODEL)
    offline.reset(2)
    a = offline.run(f[:100])[0]
    offline.fixed_genre = "C"
    b = offline.run(f[100:])[0]
    np.testing.assert_array_equal(np.stack(steps), np.concatenate([a, b]))
    slow = Dancer(load_checkpoint(SAMPLING_MODEL), fast=False)  # the PyTorch step reads it too
    slow.fixed_genre = "C"
    fast = load_dancer(SAMPLING_MODEL)
    fast.fixed_genre = "C"
    want = fast.generate(f[:150], seed=5)[0]
    np.testing.assert_allclose(slow.generate(f[:150], seed=5)[0], want, rtol=1e-4, atol=1e-4)


@pytest.mark.skipif(not DETERMINISTIC_MODEL.is_file(), reason="paper model not present")
def test_a_model_without_a_genre_reading_refuses_a_genre(tmp_path) -> None:
    from helpers import music

    from livedance.model.dancer import load_dancer

    d = load_dancer(DETERMINISTIC_MODEL)
    with pytest.raises(ValueError, match="no music genre reading"):
        d.fixed_genre = "W"
    d.fixed_genre = None  # nothing set: fine
    song = write_wav(tmp_path / "s.wav", music(3.0, 22050), 22050)
    r = run_cli("replay", str(song), "--model", str(DETERMINISTIC_MODEL), "--genre", "waltz",
                "--out", str(tmp_path / "o.npz"), "--quiet")  # fmt: skip
    line = one_error_line(r)
    assert line == (
        f"livedance: error: --genre waltz: {DETERMINISTIC_MODEL} cannot dance a genre set by "
        "hand (it has no music genre reading)"
    )
    assert not (tmp_path / "o.npz").exists()


@needs_model
def test_replay_genre_dances_the_genre_set_with_one_song_and_with_several(tmp_path, dwm_dir):
    from livedance.audio.decode import load_audio
    from livedance.cli.main import main

    x, sr = load_audio(dwm_dir / "DANCE_R_6" / "audio.mp3", duration=12.0)  # heard as a waltz
    songs = [write_wav(tmp_path / f"{n}.wav", x, sr) for n in ("r6", "again")]

    def replay(name: str, *extra: str):
        out = tmp_path / f"{name}.npz"
        argv = ["replay", str(songs[0]), "--out", str(out), "--quiet", "--seed", "1"]
        assert main([*argv, *extra]) == 0
        return np.load(out)["poses"]

    plain, auto, rumba = replay("p"), replay("a", "--genre", "auto"), replay("r", "--genre", "R")
    np.testing.assert_array_equal(plain, auto)
    assert rumba.shape == plain.shape and np.abs(rumba - plain).mean() > 0
    out = tmp_path / "batch"
    out.mkdir()
    argv = ["replay", *map(str, songs), "--out-dir", str(out), "--quiet", "--seed", "1"]
    assert main([*argv, "--genre", "rumba"]) == 0
    for name in ("r6", "again"):
        np.testing.assert_array_equal(np.load(out / f"{name}.npz")["poses"], rumba)
    r = run_cli("replay", str(songs[0]), "--genre", "salsa", "--out", str(tmp_path / "x.npz"))
    assert one_error_line(r).startswith(
        "livedance: error: --genre 'salsa' is not a genre (auto, cha-cha, rumba, tango, waltz)"
    )


@needs_model
def test_a_genre_set_on_one_dancer_leaves_another_of_the_same_checkpoint_as_it_was(opening):
    from livedance.model.checkpoint import load_checkpoint
    from livedance.model.dancer import Dancer

    ck = load_checkpoint(SAMPLING_MODEL)
    f = opening.features[:100]
    a, b = Dancer(ck, fast=False), Dancer(ck, fast=False)  # both on the checkpoint's PyTorch model
    plain = b.generate(f, seed=0)[0]
    a.fixed_genre = "R"
    assert not np.allclose(a.generate(f, seed=0)[0], plain)
    np.testing.assert_array_equal(b.generate(f, seed=0)[0], plain)
    a.fixed_genre = None
    np.testing.assert_array_equal(a.generate(f, seed=0)[0], plain)


@needs_model
def test_the_evals_memo_of_dances_tells_a_genre_set_by_hand_from_the_estimators(opening) -> None:
    from livedance.eval.sampled import memo_generate
    from livedance.model.dancer import load_dancer

    d = load_dancer(SAMPLING_MODEL)
    generate = memo_generate(d)
    f = opening.features[:100]
    plain = generate(f, 3)
    d.fixed_genre = "R"
    rumba = generate(f, 3)
    assert not np.array_equal(rumba, plain)
    np.testing.assert_array_equal(rumba, d.generate(f, seed=3)[0])
    d.fixed_genre = None
    assert generate(f, 3) is plain  # made once
