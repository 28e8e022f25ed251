"""models/tempo_study.py and score_ceiling.py's bar lock: the measurements behind the model
card's "The dance's tempo (stop 35)"."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import load_script

from livedance.model import SAMPLING_MODEL

FPS = 25.0


def _script(name: str):
    return load_script(name)


def test_the_slip_is_zero_where_a_row_goes_on_as_its_source_went_on() -> None:
    study = _script("tempo_study")
    bar = study.BAR_FRAMES
    phase = [2 * np.pi * np.arange(300) / bar, 2 * np.pi * np.arange(300) / bar + 1.0]
    sources = np.array([[0, 20], [0, 30], [0, 25], [1, 100], [0, 40]])
    waltz = np.array([True, True])
    # row 0 then row 1: its source's next window (0 frames); row 1 then row 2: 15 frames back
    # in a bar of 51; row 2 then row 3: another waltz, 1 radian on; row 3 then a rumba's row
    slips = study.slips([0, 1, 2], sources, phase, waltz, 10)
    assert slips == pytest.approx([0.0, -15.0])
    slips = study.slips([2, 3], sources, phase, waltz, 10)
    assert slips == pytest.approx([(100 - 35) % bar + bar / (2 * np.pi)], abs=1e-6)  # 14 + 8.1
    assert study.slips([3, 4], sources, phase, np.array([True, False]), 10) == []


def test_the_bar_phase_of_a_steady_dance_runs_at_its_repeat() -> None:
    study = _script("tempo_study")
    t = np.arange(1000)
    x = 0.02 * (1 + 0.5 * np.sin(2 * np.pi * t / 50.0))  # the joints' step: a repeat of 50 frames
    poses = np.zeros((1000, 23, 3))
    poses[:, :, 0] = np.cumsum(x)[:, None]
    ph = np.unwrap(study.bar_phase(poses, FPS, study.WALTZ_BAR))
    rate = np.polyfit(t[200:800], ph[200:800], 1)[0]
    assert rate == pytest.approx(2 * np.pi / 50.0, rel=0.01)


def test_the_music_tells_the_bar_where_its_feature_repeats_with_the_dance() -> None:
    from types import SimpleNamespace

    study = _script("tempo_study")
    t = np.arange(2000)
    step = 0.02 * (1 + 0.5 * np.sin(2 * np.pi * t / 50.0))  # the joints' step: 30 a minute
    poses = np.zeros((2000, 23, 3))
    poses[:, :, 0] = np.cumsum(step)[:, None]
    features = np.stack([np.sin(2 * np.pi * t / 50.0 + 1.0),  # the dance's bar, offset
                         np.sin(2 * np.pi * t / 62.5)], 1)  # 24 a minute  # fmt: skip
    song = SimpleNamespace(poses=poses, features=features)
    assert study.music_bar([song, song], 0, FPS) == (2, 1.0)
    assert study.music_bar([song], 1, FPS) == (0, 0.0)


def test_a_constant_offset_locks_and_another_tempo_does_not() -> None:
    ceiling = _script("score_ceiling")
    t = np.arange(1500) / FPS
    dance = np.sin(2 * np.pi * 0.5 * t)
    same = ceiling.window_phasors(np.sin(2 * np.pi * 0.5 * t - 1.3), 30.0, FPS)
    other = ceiling.window_phasors(np.sin(2 * np.pi * 0.53 * t), 30.0, FPS)
    mine = ceiling.window_phasors(dance, 30.0, FPS)
    assert len(mine) == 1500 // ceiling.LOCK_WINDOW
    assert ceiling.locking(mine, same) == pytest.approx(1.0, abs=1e-9)
    assert ceiling.locking(mine, other) < 0.5


@pytest.fixture(scope="module")
def shipped(dwm_dir):
    """The shipped model, the split, and each codebook row's training window."""
    if not SAMPLING_MODEL.is_file():
        pytest.skip("shipped model not present")
    from livedance.eval.harness import load_split
    from livedance.model.checkpoint import load_checkpoint

    study = _script("tempo_study")
    ck = load_checkpoint(SAMPLING_MODEL)
    split, test = load_split(str(dwm_dir), "test")
    train = list(split.train)
    return study, ck, train, test, study.row_sources(ck, train)


def test_every_piece_is_a_training_window_and_rebuilt_from_them_a_waltz_keeps_its_bar(
    shipped,
) -> None:
    from livedance.eval import metrics

    study, ck, train, test, src = shipped
    book = np.asarray(ck.weights["piece_book"], np.float32)
    width = book.shape[1]
    for row in (0, 1, 777, len(book) - 1):
        i, start = src[row]
        x, _ = study.channels(ck, train[i])
        np.testing.assert_allclose(x[start : start + width], book[row], atol=0.05)
    waltz = next(s for s in test if s.genre == "W")
    again = study.rebuilt(ck, ck.model, waltz)
    assert again.shape[1:] == waltz.poses.shape[1:] and len(again) >= len(waltz.poses) - 10
    real = metrics.joint_speed(waltz.poses, FPS)[study.SKIP :]
    got = metrics.joint_speed(again, FPS)[study.SKIP :]
    assert study.peak_per_minute(got, FPS) == pytest.approx(
        study.peak_per_minute(real, FPS), rel=0.02
    )


def test_the_shipped_model_goes_on_in_a_held_out_waltzs_bar(shipped) -> None:
    """The phase prior, on in the shipped model since stop 36: from 10 s into a held-out waltz
    the drawn rows start nearer where the row before ended in its dance's bar than the same
    model's draws without the prior (mean slip about -0.1 frames against -0.7, two thirds of
    the draws within 2 frames against about half)."""
    from livedance.model.dancer import Dancer

    study, ck, train, test, src = shipped
    assert ck.config.piece_phase > 0 and ck.config.piece_phase_member > 0
    phases, waltz = study.train_phases(train, FPS)
    song = next(s for s in test if s.genre == "W")
    # the same checkpoint without the prior: its settings at 0 and its two tables left out
    off = dataclasses.replace(
        ck, config=dataclasses.replace(ck.config, piece_phase=0.0, piece_phase_member=0.0),
        weights={k: v for k, v in ck.weights.items() if k not in ("piece_phase", "phase_genres")},
        _model=None,
    )  # fmt: skip
    slips = {}
    for name, model in (("on", ck), ("off", off)):
        dancer = Dancer(model)
        slips[name] = np.concatenate([
            study.slips(study.danced(dancer, song.features[:1500], seed)[1][study.SKIP // 10 :],
                        src, phases, waltz, ck.config.piece_length) for seed in (0, 1)
        ])  # fmt: skip
    on, off = slips["on"], slips["off"]
    assert len(on) > 100 and len(off) > 100
    assert abs(on.mean()) < 0.5 * abs(off.mean()), (on.mean(), off.mean())
    assert np.mean(np.abs(on) < 2) > np.mean(np.abs(off) < 2) + 0.08


def test_every_song_reads_each_song_whole_and_only_waltzes_at_other_tempi(tmp_path, dwm_dir):
    """Measurement 7 on a data folder of one tango: its whole audio at its own tempo only (a
    genre the clock does not follow: at 1 throughout), in the measurement's table."""
    if not SAMPLING_MODEL.is_file():
        pytest.skip("shipped model not present")
    from livedance.model.dancer import load_dancer

    study = _script("tempo_study")
    (tmp_path / "DANCE_T_5").symlink_to(dwm_dir / "DANCE_T_5")
    lines: list[str] = []
    out = study.every_song(load_dancer(SAMPLING_MODEL), str(tmp_path), lines.append)
    assert out == {("DANCE_T_5", 1.0): (0.0, 1.0)}
    assert lines[0] == "   1 times as fast: 0 of 1 songs off 1 somewhere"
    assert lines[1:] == [
        f"   {r:g} times as fast: 0 of 0 songs off 1 somewhere" for r in study.RATES
    ]


def test_the_hand_set_table_dances_each_song_with_the_clock_and_at_the_rate_set(dwm_dir) -> None:
    """Measurement 8 on one held-out rumba's first 60 s (features given for every speed, as
    measurement 6 leaves them): at the rate set the dance is slower or faster than at its own
    tempo as the rate says, and the dancer is left with no rate set."""
    if not SAMPLING_MODEL.is_file():
        pytest.skip("shipped model not present")
    from livedance.eval.harness import load_split
    from livedance.model.dancer import load_dancer

    study = _script("tempo_study")
    dancer = load_dancer(SAMPLING_MODEL)
    split, _ = load_split(str(dwm_dir), "test")
    song = next(s for s in split.val if s.name == "DANCE_R_8")
    audio = {(song.name, r): study.heard_at(dwm_dir / song.name / "audio.mp3", r,
                                            dancer.feature_config, seconds=60.0)
             for r in (1.0, *study.RATES)}  # fmt: skip
    lines: list[str] = []
    out = study.hand_set_table(dancer, {"one rumba": [song]}, audio, str(dwm_dir), lines.append)
    assert dancer.fixed_tempo is None
    assert len(lines) == 3 + len(study.RATES) and lines[-1].startswith("| one rumba | 1.25 times")
    for rate in study.RATES:
        clock, set_ = out["one rumba", rate]["clock"], out["one rumba", rate]["set"]
        assert np.isnan(clock[0]) and np.isnan(set_[0])  # no waltz bar for a rumba
        # slower at 0.8 and faster at 1.25, by at least half the rate's step (one draw a speed)
        assert np.log(set_[1]) / np.log(rate) > 0.5, (rate, set_)
        assert 0.0 <= clock[2] <= 1.0 and 0.0 <= set_[2] <= 1.0


def test_the_model_own_pace_is_measured_at_the_gain_asked_and_the_checkpoint_is_left_as_it_was(
    shipped,
) -> None:
    """Measurement 9 (``own_pace``): the median over the songs of the generated bar from 10 s in
    over the real dance's, danced at the gain asked (the same as a copy of the checkpoint with
    that gain), the checkpoint's own gain put back after."""
    from livedance.eval import metrics
    from livedance.model.dancer import Dancer

    study, ck, train, test, src = shipped
    waltzes = [s for s in train if s.genre == "W"][:3]

    def by_hand(model) -> float:
        d = Dancer(model)
        return float(np.median([
            study.peak_per_minute(metrics.joint_speed(study.clocked(d, s.features, 0)[0], FPS)
                                  [study.SKIP :], FPS)
            / study.peak_per_minute(metrics.joint_speed(s.poses, FPS)[study.SKIP :], FPS)
            for s in waltzes
        ]))  # fmt: skip

    dancer = Dancer(ck)
    unit = dataclasses.replace(ck, config=dataclasses.replace(ck.config, tempo_gain=1.0))
    assert ck.config.tempo_gain > 1.0
    assert study.own_pace(dancer, waltzes, 1, 1.0) == by_hand(unit)
    assert dancer.config.tempo_gain == ck.config.tempo_gain  # put back
    assert study.own_pace(dancer, waltzes, 1, ck.config.tempo_gain) == by_hand(ck)
