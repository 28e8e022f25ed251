"""The tempo clock (``ModelConfig.tempo_follow``, ``livedance.model.clock``): it reads how much
faster the music is than the training songs, and steps the model that many times a frame."""

from __future__ import annotations

import numpy as np
import pytest

from livedance.features import FeatureConfig
from livedance.model.clock import (
    AGREE,
    BINS,
    HOP,
    WINDOW,
    TempoClock,
    lag_profile,
    read_rate,
)
from livedance.train.clock import template, tempo_tables

NAMES = list(FeatureConfig().names)
F = len(NAMES)
ONSET, BEAT, BPM = NAMES.index("onset_strength"), NAMES.index("beat"), NAMES.index("bpm")


def pulses(period: float, n: int, seed: int = 0) -> np.ndarray:
    """An onset strength (n,) with a strong pulse every ``period`` frames, a weaker one every
    third of it (a waltz's bar and beats), and noise."""
    t = np.arange(n)
    rng = np.random.default_rng(seed)
    bar = np.exp(-(((t % period) / 2.0) ** 2))
    beat = 0.5 * np.exp(-(((t % (period / 3)) / 2.0) ** 2))
    return bar + beat + 0.1 * rng.random(n)


def test_a_faster_song_reads_as_that_much_faster_at_any_offset_and_scale() -> None:
    ref = template([pulses(51.0, 3000, seed=s) for s in range(3)])
    assert ref.shape == (BINS,) and np.linalg.norm(ref) == pytest.approx(1.0)
    for rate in (0.8, 1.0, 1.25):
        x = pulses(51.0 / rate, WINDOW, seed=7)
        got, score = read_rate(ref, lag_profile(x))
        assert got == pytest.approx(rate, rel=0.03)
        assert score > 0.8
        assert read_rate(ref, lag_profile(3.0 * x - 5.0))[0] == got  # an affine map reads alike


def test_the_tables_follow_a_genre_of_three_songs_that_agree_and_not_one_of_fewer() -> None:
    songs, genres = [], []
    kinds = [("W", 51.0), ("W", 50.0), ("W", 52.0), ("C", 40.0), ("C", 40.5), ("T", 30.0)]
    for i, (g, period) in enumerate(kinds):
        f = np.zeros((2500, F), np.float32)
        f[:, ONSET] = pulses(period, 2500, seed=i)
        songs.append(f)
        genres.append(g)
    tables, followed, share = tempo_tables(songs, genres, NAMES)
    assert tables.shape == (3, BINS)  # C, T, W: sorted
    assert list(followed) == [0.0, 0.0, 1.0]  # two cha-chas agree, but two are not a genre
    assert share[0] > 0.9 and np.isnan(share[1]) and share[2] > 0.9


class Counter:
    """A stand-in for the network, so the clock's arithmetic can be checked exactly: each
    internal step's pose is [how many steps came before it, the onset strength heard, the beat
    heard, the tempo heard]."""

    def __init__(self) -> None:
        self.n = 0
        self.heard: list[np.ndarray] = []

    def __call__(self, rows: np.ndarray) -> np.ndarray:
        out = []
        for r in rows:
            out.append([self.n, r[ONSET], r[BEAT], r[BPM]])
            self.heard.append(r.copy())
            self.n += 1
        return np.array(out, np.float32).reshape(len(rows), 4)


def clock_at(rate: float) -> TempoClock:
    """A clock that follows its one genre, with a rate set (as three readings would)."""
    c = TempoClock(np.zeros((1, BINS)), np.ones(1), NAMES, np.zeros(F), np.ones(F))
    c.rate = rate
    return c


def frames(n: int) -> np.ndarray:
    x = np.zeros((n, F), np.float32)
    x[:, ONSET] = np.arange(n)
    x[::4, BEAT] = 1.0
    x[:, BPM] = 1.2
    return x


@pytest.mark.parametrize("rate", [0.8, 1.25, 1.41])
def test_at_a_rate_the_model_steps_that_often_and_each_frame_is_shown_between_two_steps(rate):
    c, net = clock_at(rate), Counter()
    x = frames(HOP - 5)  # within the first stretch: no reading changes the rate
    y, rates = c.advance(x, net, lambda: np.ones(1))
    tau = np.maximum(rate * np.arange(1, len(x) + 1) - 1.0, 0)  # frame t at (t + 1) r - 1
    assert np.all(rates == rate)
    np.testing.assert_allclose(y[:, 0], tau, atol=1e-5)  # between the steps about it
    assert net.n == int(np.ceil(tau[-1])) + 1
    heard = np.array(net.heard)
    np.testing.assert_allclose(heard[:, BPM], 1.2 / rate, rtol=1e-6)  # the tempo it learnt
    assert heard[:, BEAT].sum() == x[:, BEAT].sum()  # every beat heard once, none twice


def test_at_rate_one_the_model_steps_once_a_frame_and_its_poses_are_shown_as_they_are() -> None:
    c, net = clock_at(1.0), Counter()
    x = frames(300)
    y, rates = c.advance(x, net, lambda: np.ones(1))
    assert np.all(rates == 1.0) and net.n == 300
    np.testing.assert_array_equal(y, Counter()(x))


def test_a_stream_in_blocks_of_any_size_is_the_stream_frame_by_frame() -> None:
    rng = np.random.default_rng(3)
    x = np.zeros((2 * WINDOW, F), np.float32)
    x[:, ONSET] = pulses(51.0 / 1.25, len(x))
    x[:, BEAT] = rng.random(len(x)) < 0.1
    ref = template([pulses(51.0, 3000, seed=s) for s in range(3)])[None]

    def stream(blocks):
        c, net = TempoClock(ref, np.ones(1), NAMES, np.zeros(F), np.ones(F)), Counter()
        ys, t = [], 0
        for b in blocks:  # an empty block gives no frames
            ys.append(c.advance(x[t : t + b], net, lambda: np.ones(1))[0])
            t += b
        return np.concatenate(ys), c

    whole, c = stream([len(x)])
    assert c.rate == pytest.approx(1.25, rel=0.03)  # read, three readings agreeing
    one, _ = stream([1] * len(x))
    np.testing.assert_array_equal(whole, one)
    ends = np.unique(np.cumsum(rng.integers(1, 97, 40)).clip(0, len(x)))
    some, _ = stream(np.diff(np.concatenate([[0], ends, [len(x)]])).tolist())
    np.testing.assert_array_equal(whole, some)


def test_the_rate_moves_only_where_readings_agree_and_not_for_a_genre_in_doubt_or_not_followed():
    ref = template([pulses(51.0, 3000, seed=s) for s in range(3)])
    tables = np.stack([ref, ref, ref])
    fast = np.zeros((WINDOW + HOP * (AGREE + 1), F), np.float32)
    fast[:, ONSET] = pulses(51.0 / 1.25, len(fast))
    waltz = np.array([0.1, 0.2, 0.7])  # the steady reading names the followed genre clearly
    near = np.zeros_like(fast)
    near[:, ONSET] = pulses(51.0 / 1.05, len(near))
    c = TempoClock(tables, np.array([0.0, 0.0, 1.0]), NAMES, np.zeros(F), np.ones(F))
    c.advance(near, Counter(), lambda: waltz)
    assert c.readings and all(v == pytest.approx(1.05, rel=0.03) for v in c.readings)
    assert c.rate == 1.0  # read, but within the training waltzes' own spread: danced at 1
    c = TempoClock(tables, np.array([0.0, 0.0, 1.0]), NAMES, np.zeros(F), np.ones(F))
    c.advance(fast[: WINDOW + HOP * (AGREE - 1)], Counter(), lambda: waltz)
    assert c.rate == 1.0  # two readings: not yet
    c.advance(fast[WINDOW + HOP * (AGREE - 1) :], Counter(), lambda: waltz)
    assert c.rate == pytest.approx(1.25, rel=0.03)
    c.advance(fast[-HOP:], Counter(), lambda: np.array([0.3, 0.3, 0.4]))
    assert c.rate == 1.0  # the followed genre named, but in doubt (as after a change of song)
    c.advance(fast[-HOP * AGREE :], Counter(), lambda: waltz)
    assert c.rate == pytest.approx(1.25, rel=0.03)  # three readings again
    c.advance(fast[-HOP:], Counter(), lambda: np.array([0.0, 0.9, 0.1]))
    assert c.rate == 1.0  # the genre heard is not followed: back to its own pace


def test_music_that_slows_down_midstream_is_followed_once_three_readings_agree() -> None:
    """A stream at the template's tempo, then the same rhythm 0.8 times as fast: the clock holds
    1, then follows the change once three readings of the slower music agree."""
    ref = template([pulses(51.0, 3000, seed=s) for s in range(3)])
    x = np.zeros((4 * WINDOW, F), np.float32)
    x[: 2 * WINDOW, ONSET] = pulses(51.0, 2 * WINDOW, seed=1)
    x[2 * WINDOW :, ONSET] = pulses(51.0 / 0.8, 2 * WINDOW, seed=2)
    c = TempoClock(ref[None], np.ones(1), NAMES, np.zeros(F), np.ones(F))
    c.advance(x[: 2 * WINDOW], Counter(), lambda: np.ones(1))
    assert c.rate == 1.0 and len(c.readings) == AGREE
    c.advance(x[2 * WINDOW :], Counter(), lambda: np.ones(1))
    assert c.rate == pytest.approx(0.8, rel=0.03)


def test_a_rate_set_by_hand_is_stepped_from_the_next_frame_whatever_the_readings_say() -> None:
    """``TempoClock.fixed`` (``--tempo-rate``, ``/livedance/control/tempo``): music read at 1.25
    is stepped at the 0.8 set from the first frame; the readings go on, so clearing the rate
    gives back at once the one they agree on. Out of range is a ValueError naming it."""
    from livedance.model.clock import MAX_FIXED, MIN_FIXED

    ref = template([pulses(51.0, 3000, seed=s) for s in range(3)])[None]
    x = np.zeros((2 * WINDOW, F), np.float32)
    x[:, ONSET] = pulses(51.0 / 1.25, len(x))
    c, net = TempoClock(ref, np.ones(1), NAMES, np.zeros(F), np.ones(F), fixed=0.8), Counter()
    y, rates = c.advance(x, net, lambda: np.ones(1))
    assert np.all(rates == 0.8) and c.rate == 0.8
    assert net.n == int(np.ceil(0.8 * len(x) - 1.0)) + 1  # 0.8 internal steps a frame
    assert c.heard == pytest.approx(1.25, rel=0.03)  # what the music says, held back
    c.fixed = None
    assert c.rate == c.heard
    assert np.all(c.advance(x[:HOP], net, lambda: np.ones(1))[1] == c.heard)
    c.fixed = 1.0
    assert c.rate == 1.0
    for bad in (MIN_FIXED - 0.01, MAX_FIXED + 0.01, float("nan"), 0.0):
        with pytest.raises(ValueError, match="tempo rate"):
            c.fixed = bad
    assert c.fixed == 1.0  # a refused rate leaves the one set


def test_a_clock_that_does_not_follow_reads_nothing_and_steps_at_one_or_the_rate_set() -> None:
    ref = template([pulses(51.0, 3000, seed=s) for s in range(3)])[None]
    x = np.zeros((2 * WINDOW, F), np.float32)
    x[:, ONSET] = pulses(51.0 / 1.25, len(x))

    def unread() -> np.ndarray:
        raise AssertionError("a clock that does not follow asks for no genre reading")

    c = TempoClock(ref, np.ones(1), NAMES, np.zeros(F), np.ones(F), follow=False)
    assert np.all(c.advance(x, Counter(), unread)[1] == 1.0) and c.readings == []
    c.fixed = 1.25
    net = Counter()
    assert np.all(c.advance(x[:HOP], net, unread)[1] == 1.25) and net.n > HOP


def test_the_gain_steps_the_model_faster_only_while_a_followed_genre_is_heard() -> None:
    """``TempoClock(gain=)`` (``ModelConfig.tempo_gain``): checked every ``HOP`` frames from a
    stream's start, the model is stepped ``gain`` times the music's rate (``tempo``: read, or set
    by hand) while the steady reading names a followed genre clearly, and at that rate otherwise;
    before ``FIRST`` frames nothing is read, and a clock that does not follow has no gain."""
    ref = template([pulses(51.0, 3000, seed=s) for s in range(3)])
    tables = np.stack([ref, ref, ref])
    genres = np.array([0.0, 0.0, 1.0])  # the waltz followed
    x = np.zeros((WINDOW + HOP * (AGREE + 1), F), np.float32)
    x[:, ONSET] = pulses(51.0 / 1.25, len(x))
    waltz, doubt, rumba = (
        np.array([0.1, 0.2, 0.7]),
        np.array([0.3, 0.3, 0.4]),
        np.array([0, 0.9, 0.1]),
    )
    c, net = TempoClock(tables, genres, NAMES, np.zeros(F), np.ones(F), gain=1.1), Counter()
    _, rates = c.advance(x[:HOP], net, lambda: np.zeros(3))  # nothing heard yet
    assert np.all(rates == 1.0) and net.n == HOP
    _, rates = c.advance(x[HOP : 2 * HOP], net, lambda: waltz)
    assert np.all(rates == pytest.approx(1.1)) and c.tempo == 1.0 and c.readings == []
    assert net.n == pytest.approx(HOP + 1.1 * HOP, abs=2)
    _, rates = c.advance(x[2 * HOP : 3 * HOP], net, lambda: doubt)
    assert np.all(rates == 1.0)  # in doubt: the music's rate, 1
    c.advance(x[3 * HOP :], net, lambda: waltz)
    assert c.tempo == pytest.approx(1.25, rel=0.03)  # read from FIRST frames on
    assert c.rate == pytest.approx(1.1 * c.tempo)
    c.fixed = 0.8
    assert (c.tempo, c.rate) == (0.8, pytest.approx(0.88))  # the rate set is the music's
    c.advance(x[:HOP], net, lambda: rumba)
    assert c.rate == 0.8  # a genre not followed: no gain
    c = TempoClock(tables, genres, NAMES, np.zeros(F), np.ones(F), follow=False, gain=1.1)
    c.fixed = 0.8
    assert c.rate == 0.8 and np.all(c.advance(x[:HOP], Counter(), lambda: waltz)[1] == 0.8)


# the shipped model: the clock in the Dancer, live and offline alike


@pytest.fixture(scope="module")
def waltz(dwm_dir):
    """The shipped model's checkpoint, its form without the clock, and a held-out waltz whose
    music the clock reads at the training tempo (DANCE_W_7, a test song; DANCE_W_12's features
    played 0.8 times as fast fall into doubt, their steady reading's waltz share 0.48-0.50, for
    20 s once the gain steps the model faster: models/README.md "The model's own pace")."""
    import dataclasses

    from livedance.eval.harness import load_split
    from livedance.model import SAMPLING_MODEL
    from livedance.model.checkpoint import load_checkpoint

    if not SAMPLING_MODEL.is_file():
        pytest.skip("shipped model not present")
    ck = load_checkpoint(SAMPLING_MODEL, reader="numpy")
    off = dataclasses.replace(
        ck, config=dataclasses.replace(ck.config, tempo_follow=0.0),
        weights={k: v for k, v in ck.weights.items() if k not in ("tempo_template", "tempo_genres")},
    )  # fmt: skip
    split, test = load_split(str(dwm_dir), "test")
    song = next(s for s in [*split.val, *test] if s.name == "DANCE_W_7")
    return ck, off, song


def slower(song, rate: float = 0.8) -> np.ndarray:
    from livedance.train.augment import stretch_features

    return stretch_features(song.features, rate, NAMES, np.zeros(F), np.ones(F))


def test_the_shipped_model_dances_a_waltz_played_slower_slower(waltz) -> None:
    """Played 0.8 times as fast, the held-out waltz is read at about 0.8 once three readings
    agree (30 s in), and from then on the dance goes through its bar about 0.8 times as often
    as the same model's without the clock, which dances it at the training tempo."""
    from livedance.eval.metrics import joint_speed
    from livedance.model.dancer import Dancer
    from livedance.model.pieces import WALTZ_BAR, peak_per_minute

    ck, off, song = waltz
    assert ck.config.tempo_follow > 0
    f = slower(song)
    on = Dancer(ck)
    on.reset(0)
    joints, _ = on.run(f)
    rate = on.tempo_rate
    assert rate == pytest.approx(0.8, rel=0.04)
    late = slice(WINDOW + HOP * (AGREE - 1), None)
    bar_on = peak_per_minute(joint_speed(joints[late], 25.0), 25.0, *WALTZ_BAR)
    bar_off = peak_per_minute(joint_speed(Dancer(off).generate(f)[0][late], 25.0), 25.0, *WALTZ_BAR)
    assert bar_on / bar_off == pytest.approx(0.8, abs=0.06), (bar_on, bar_off)


def test_at_the_training_tempo_a_waltz_is_stepped_at_the_gain_and_at_a_gain_of_one_as_its_own(
    waltz,
) -> None:
    """Where the clock reads the training tempo (DANCE_W_7) the music's rate is 1, and the
    model is stepped at its ``tempo_gain`` (the shipped model's bar is slower than its dancers':
    tempo_study.py's measurement 9) once the steady reading names the waltz; at a gain of 1 the
    dance is the model's own, bit for bit."""
    import dataclasses

    from livedance.model.dancer import Dancer

    ck, off, song = waltz
    gain, n = ck.config.tempo_gain, len(song.features)
    assert 1.0 < gain < 1.1
    on = Dancer(ck)
    a = on.generate(song.features, seed=3)
    assert on.tempo_rate == 1.0 and on.step_rate == gain
    assert n + 0.8 * (gain - 1.0) * n < on._clock.steps <= gain * n + 1  # the gain from 10 s in
    unit = dataclasses.replace(ck, config=dataclasses.replace(ck.config, tempo_gain=1.0))
    own = Dancer(unit)
    b = own.generate(song.features, seed=3)
    assert own.step_rate == 1.0 and own._clock.steps == n
    assert not np.array_equal(a[0], b[0])
    c = Dancer(off).generate(song.features, seed=3)
    np.testing.assert_array_equal(b[0], c[0])
    np.testing.assert_array_equal(b[1], c[1])


def test_live_steps_and_an_offline_run_dance_the_same_while_the_clock_follows(waltz) -> None:
    """Frame by frame (``Dancer.step``, as live) and in blocks (``Dancer.run``, as replay) the
    clock steps the model alike, bit for bit, and a snapshot taken back leaves no trace."""
    from livedance.model.dancer import Dancer

    ck, _, song = waltz
    f = slower(song)[:900]
    live = Dancer(ck)
    live.reset(1)
    steps = [live.step(row) for row in f]
    assert live.tempo_rate != 1.0  # it follows by the end
    offline = Dancer(ck)
    offline.reset(1)
    joints, root = offline.run(f[:450])
    snap, heading = offline.snapshot(), offline.root_state
    offline.run(f[450:600])
    offline.restore(snap)  # the model and its clock (the root goes on where it is: set it back)
    offline.root_state = heading
    more, more_root = offline.run(f[450:])
    np.testing.assert_array_equal(np.stack([j for j, _ in steps]), np.concatenate([joints, more]))
    np.testing.assert_array_equal(
        np.stack([r for _, r in steps]), np.concatenate([root, more_root])
    )


def test_a_waltz_played_slower_at_its_pitch_through_the_live_extractor_is_danced_slower(
    waltz, dwm_dir
):
    """End to end, as a microphone hears a DJ slow a song down: DANCE_W_7's first 80 s played
    0.8 times as fast at its pitch (libavfilter's atempo) and through the streaming extractor at
    the live hop; the clock reads about 0.8 by the end. At its own tempo it stays at 1."""
    from helpers import load_script

    from livedance.model.dancer import Dancer

    study = load_script("tempo_study")
    ck, _, song = waltz
    path = dwm_dir / song.name / "audio.mp3"
    dancer = Dancer(ck)
    rates = {}
    for speed in (1.0, 0.8):
        feats = study.heard_at(path, speed, dancer.feature_config, seconds=80.0)
        assert len(feats) == pytest.approx(80.0 * 25.0 / speed, rel=0.01)
        _, r = study.clocked(dancer, feats, 0)
        rates[speed] = r
    assert np.all(rates[1.0] == 1.0)
    assert rates[0.8][-1] == pytest.approx(0.8, rel=0.03)
    assert np.mean(rates[0.8] != 1.0) > 0.5  # from 30 s in, of the 100 s


def test_told_not_to_follow_the_dancer_keeps_the_training_tempo(waltz) -> None:
    """``Dancer.tempo_follow = False`` (``--no-tempo-follow`` of live, play and replay) dances a
    slowed waltz as the same checkpoint without a clock does, from the next stream on."""
    from livedance.cli.main import build_parser
    from livedance.cli.options import apply_config, show_options
    from livedance.model.dancer import Dancer

    ck, off, song = waltz
    f = slower(song)[:1000]
    dancer = Dancer(ck)
    assert dancer.tempo_follow
    dancer.tempo_follow = False
    a = dancer.generate(f, seed=2)[0]  # generate starts a new stream
    np.testing.assert_array_equal(a, Dancer(off).generate(f, seed=2)[0])
    assert dancer.tempo_rate == 1.0
    for command in ("live", "play"):
        song_arg = ["song.mp3"] if command == "play" else []
        for flags, follow in ((["--no-tempo-follow"], False), ([], True)):
            args = build_parser(command).parse_args([command, *song_arg, *flags])
            apply_config(args, None)  # the defaults a live config file would leave
            assert show_options(args)["tempo_follow"] is follow
        args = build_parser(command).parse_args([command, *song_arg, "--tempo-rate", "0.8"])
        apply_config(args, None)
        assert show_options(args)["tempo_rate"] == 0.8  # into SessionOptions.tempo_rate
    replay = build_parser("replay").parse_args(["replay", "song.mp3", "--no-tempo-follow"])
    assert replay.tempo_follow is False


def test_the_session_sends_the_rate_and_the_genre_the_dancer_follows(waltz) -> None:
    """Over OSC, frame by frame through the session's hooks (as ``live`` and ``play``): the tempo
    clock's rate and the genre the steady reading names (``/livedance/dancer``), with the genre
    names beside the meta (``/livedance/genres``): a slowed waltz is sent as a waltz danced at
    about 0.8 once the clock follows, and at 1 before."""
    import time

    from helpers import UdpCollector

    from livedance.model.dancer import Dancer
    from livedance.run.hooks import PoseChain, build_hooks, genre_names
    from livedance.run.session import SessionOptions
    from livedance.sinks.osc import OscSender, OscTarget

    ck, _, song = waltz
    f = slower(song)[:900]
    dancer = Dancer(ck)
    dancer.reset(1)
    rx = UdpCollector()
    try:
        with OscSender([OscTarget("127.0.0.1", rx.port)], dancer.skeleton, dancer.fps,
                       genres=genre_names(dancer)) as sender:  # fmt: skip
            chain = PoseChain(dancer, build_hooks(SessionOptions(), dancer, [sender]))
            sender.send_meta()
            for k, row in enumerate(f):
                joints, root, _ = chain(k, row)
                sender.send_frame(k, k / dancer.fps, joints, root)
                if k % 100 == 0:
                    time.sleep(0.01)  # the receiver's thread keeps up
            time.sleep(0.3)
        [(_, _, names)] = rx.messages("/livedance/genres")
        sent = [args for _, _, args in rx.messages("/livedance/dancer")]
    finally:
        rx.close()
    assert names == ["cha-cha", "rumba", "tango", "waltz"]
    assert len(sent) == len(f)
    rates = np.array([a[0] for a in sent])
    assert np.all(rates[: WINDOW + HOP * (AGREE - 1)] == 1.0)  # three readings before it moves
    assert rates[-1] == pytest.approx(dancer.tempo_rate) and rates[-1] == pytest.approx(
        0.8, rel=0.04
    )
    genre, weight = sent[-1][1:]
    assert names[genre] == "waltz" and (genre, weight) == (
        dancer.genre_heard[0],
        pytest.approx(dancer.genre_heard[1]),
    )
    assert weight > 0.5
    [out] = [h for h in chain.hooks if hasattr(h, "names")]  # the status line says it too
    assert out.status() == f"hears waltz {weight:.2f}, tempo {rates[-1]:.2f}x"


def test_a_dj_who_slows_a_waltz_brings_it_back_and_slows_it_again_is_followed_each_time(waltz):
    """The held-out waltz played 0.8 times as fast, then at its tempo, then 0.8 again, as one
    stream: the clock follows each change within 25 s (the 20-s window has to hear the new
    tempo, then three readings agree) and holds its rate between them."""
    from livedance.model.dancer import Dancer

    ck, _, song = waltz
    slow, own = slower(song), song.features
    stream = np.concatenate([slow, own, slow])
    dancer = Dancer(ck)
    dancer.reset(0)
    rates = []
    for a in range(0, len(stream), HOP):
        dancer.run(stream[a : a + HOP])
        rates.append(dancer.tempo_rate)
    rates = np.array(rates)
    end = (np.arange(len(rates)) + 1) * HOP  # the frames heard when each rate was taken
    change = np.cumsum([len(slow), len(own)])  # the frames where the tempo changes
    late = 25 * 25  # frames: 25 s
    locked = WINDOW + HOP * AGREE  # a stream's first three readings have agreed (35 s)
    assert np.all(rates[end <= WINDOW + HOP * (AGREE - 1)] == 1.0)
    slowed = ((end > locked) & (end <= change[0])) | (end > change[1] + late)
    assert np.allclose(rates[slowed], 0.8, rtol=0.04)
    assert np.all(rates[(end > change[0] + late) & (end <= change[1])] == 1.0)


def test_a_rate_set_by_hand_dances_a_slowed_waltz_slower_from_its_first_seconds(waltz) -> None:
    """``Dancer.fixed_tempo`` 0.8 (``--tempo-rate 0.8``) on the held-out waltz played 0.8 times
    as fast: from 10 s in, where the clock has not read it yet, the dance goes through its bar
    about 0.8 times as often as the same model's without the clock, and moves slower. Set
    between two frames of a live stream it gives, bit for bit, what an offline run set at the
    same frame gives; on a model without a tempo clock (the checkpoint without its tables) it
    steps too, and 1 leaves that model's dance as it is."""
    from livedance.eval.metrics import joint_speed
    from livedance.model.dancer import Dancer
    from livedance.model.pieces import peak_per_minute

    ck, off, song = waltz
    f = slower(song)
    bare = Dancer(off)
    base = bare.generate(f, seed=0)[0]
    set_ = Dancer(ck)
    set_.fixed_tempo = 0.8
    slow = set_.generate(f, seed=0)[0]
    n, gain = len(f), ck.config.tempo_gain  # 0.8 a frame, times the gain while a waltz is heard
    assert set_.tempo_rate == 0.8 and 0.8 * n < set_._clock.steps <= 0.8 * gain * n + 1
    late = slice(250, None)

    def bar(j: np.ndarray) -> float:
        return peak_per_minute(joint_speed(j[late], 25.0), 25.0, 15, 40)

    assert bar(slow) / bar(base) == pytest.approx(0.8, abs=0.06), (bar(slow), bar(base))
    assert joint_speed(slow[late], 25.0).mean() < 0.9 * joint_speed(base[late], 25.0).mean()
    live = Dancer(ck)
    live.reset(4)
    steps = []
    for k, row in enumerate(f[:600]):
        if k == 300:
            live.fixed_tempo = 1.25
        steps.append(live.step(row)[0])
    offline = Dancer(ck)
    offline.reset(4)
    a = offline.run(f[:300])[0]
    offline.fixed_tempo = 1.25
    b = offline.run(f[300:600])[0]
    np.testing.assert_array_equal(np.stack(steps), np.concatenate([a, b]))
    plain = bare.generate(f[:400], seed=4)[0]
    bare.fixed_tempo = 1.0
    np.testing.assert_array_equal(bare.generate(f[:400], seed=4)[0], plain)
    bare.fixed_tempo = 1.25
    fast = bare.generate(f[:400], seed=4)[0]
    assert bare._clock.steps == pytest.approx(1.25 * 400, abs=2) and not np.allclose(fast, plain)
    bare.fixed_tempo = None
    assert bare.tempo_rate == 1.0
    bare.reset(4)  # nothing set: a stream without a clock
    assert bare._clock is None
    snap = bare.snapshot()  # the rate set after it is kept when it is taken back
    bare.fixed_tempo = 0.8
    bare.run(f[:50])
    bare.restore(snap)
    assert bare.fixed_tempo == 0.8 and bare.tempo_rate == 0.8


def test_the_status_line_says_where_the_rate_was_set_by_hand(waltz) -> None:
    from livedance.model.dancer import Dancer
    from livedance.run.hooks import DancerOut

    ck, _, _ = waltz
    dancer = Dancer(ck)
    out = DancerOut(dancer, [])
    assert out.status() == "tempo 1.00x"  # a fresh stream: nothing heard yet
    dancer.fixed_tempo = 0.8
    assert out.status() == "tempo 0.80x set" and out.values()[0] == 0.8
    dancer.fixed_tempo = None
    assert out.status() == "tempo 1.00x"
    dancer.fixed_genre = "W"  # a genre set by hand is named, and said to be
    dancer.run(np.zeros((50, len(dancer.feature_config.names)), np.float32))
    assert out.status().startswith("hears waltz 0.") and out.status().endswith(" set, tempo 1.00x")
    dancer.fixed_genre = None
    assert " set" not in out.status()
