"""Tests of livedance.run.control: the OSC control input of ``livedance live --control-port``."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import free_udp_port, music, tiny_checkpoint
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from livedance.errors import DeviceError
from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL
from livedance.model.dancer import load_dancer
from livedance.run.control import (
    GENRE,
    RESET,
    TEMPERATURE,
    TEMPO,
    ControlledDancer,
    Controls,
    ControlServer,
)
from livedance.sinks.osc import OscTarget

SAMPLING = {"mixtures": 2, "context": 3}


def msg(address: str, *args) -> bytes:
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    return b.build().dgram


class FakeDancer:
    def __init__(self) -> None:
        self.temperature = 1.0
        self.fixed_tempo: float | None | str = "unset"
        self._genre: str | None = "unset"
        self.resets: list[int | None] = []
        self.steps = 0

    @property
    def fixed_genre(self):
        return self._genre

    @fixed_genre.setter
    def fixed_genre(self, code) -> None:
        if code not in (None, "C", "R", "W"):  # a model without a tango, as Dancer refuses it
            raise ValueError(f"genre {code!r} is not one of the model's (C, R, W)")
        self._genre = code

    def reset(self, seed=None) -> None:
        self.resets.append(seed)

    def step(self, f):
        self.steps += 1
        return f


@pytest.mark.parametrize(
    ("dgram", "temperature", "resets", "bad", "unknown"),
    [
        (msg(TEMPERATURE, 0.5), 0.5, [], 0, 0),
        (msg(TEMPERATURE, 2), 2.0, [], 0, 0),
        (msg(RESET), 1.0, [None], 0, 0),
        (msg(RESET, 7), 1.0, [7], 0, 0),
        (msg(TEMPERATURE, -1.0), 1.0, [], 1, 0),
        (msg(TEMPERATURE, float("nan")), 1.0, [], 1, 0),
        (msg(TEMPERATURE, 99.0), 1.0, [], 1, 0),
        (msg(TEMPERATURE, "hot"), 1.0, [], 1, 0),
        (msg(TEMPERATURE), 1.0, [], 1, 0),
        (msg(RESET, "x"), 1.0, [], 1, 0),
        (msg(RESET, -3), 1.0, [], 1, 0),
        (msg("/livedance/control/speed", 1.0), 1.0, [], 0, 1),
        (b"not osc at all", 1.0, [], 1, 0),
        (b"", 1.0, [], 1, 0),
    ],
)
def test_messages_are_applied_or_counted_and_ignored(dgram, temperature, resets, bad, unknown):
    c = Controls()
    c.handle(dgram)
    d = FakeDancer()
    ControlledDancer(d, c).step(np.zeros(3))
    assert (d.temperature, d.resets, d.steps) == (temperature, resets, 1)
    assert (c.counts.received, c.counts.bad, c.counts.unknown) == (1, bad, unknown)


@pytest.mark.parametrize(
    ("dgram", "fixed", "bad"),
    [
        (msg(TEMPO, 0.8), 0.8, 0),
        (msg(TEMPO, 2), 2.0, 0),
        (msg(TEMPO, 0.5), 0.5, 0),
        (msg(TEMPO, 0), None, 0),  # the clock's reading again
        (msg(TEMPO, 0.0), None, 0),
        (msg(TEMPO, 0.3), "unset", 1),
        (msg(TEMPO, 2.5), "unset", 1),
        (msg(TEMPO, -0.8), "unset", 1),
        (msg(TEMPO, float("inf")), "unset", 1),
        (msg(TEMPO, float("nan")), "unset", 1),
        (msg(TEMPO, "fast"), "unset", 1),
        (msg(TEMPO, True), "unset", 1),
        (msg(TEMPO), "unset", 1),
        (msg(TEMPO, 0.8, 0.9), "unset", 1),
    ],
)
def test_tempo_messages_set_the_rate_or_give_the_clock_back_or_are_counted(dgram, fixed, bad):
    c = Controls()
    c.handle(dgram)
    d = FakeDancer()
    ControlledDancer(d, c).step(np.zeros(3))
    want = pytest.approx(fixed) if isinstance(fixed, float) else fixed  # OSC floats: 32 bits
    assert d.fixed_tempo == want and (c.counts.bad, c.counts.applied) == (bad, 1 - bad)


@pytest.mark.parametrize(
    ("dgram", "fixed", "bad"),
    [
        (msg(GENRE, "rumba"), "R", 0),
        (msg(GENRE, "Cha-Cha"), "C", 0),
        (msg(GENRE, "W"), "W", 0),
        (msg(GENRE, "auto"), None, 0),  # the estimator's reading again
        (msg(GENRE, "tango"), "unset", 1),  # a genre this model has not
        (msg(GENRE, "salsa"), "unset", 1),
        (msg(GENRE, 3), "unset", 1),
        (msg(GENRE), "unset", 1),
        (msg(GENRE, "rumba", "waltz"), "unset", 1),
    ],
)
def test_genre_messages_set_the_genre_or_give_the_estimator_back_or_are_counted(dgram, fixed, bad):
    c = Controls()
    c.handle(dgram)
    d = FakeDancer()
    ControlledDancer(d, c).step(np.zeros(3))
    assert d.fixed_genre == fixed and (c.counts.bad, c.counts.applied) == (bad, 1 - bad)
    assert d.steps == 1  # the frame is danced whatever the message


def steered(tmp_path: Path, n: int, seed: int, noise: int) -> tuple:
    """A tiny sampling dancer behind controls: (dancer, n frames of seeded noise, its dance of
    them from a fresh stream with ``seed``, the controls, the controlled dancer reset to it)."""
    d = load_dancer(tiny_checkpoint(tmp_path / "m.pt", model_args=SAMPLING))
    feats = np.random.default_rng(noise).normal(size=(n, 28)).astype(np.float32) * 5
    plain, _ = d.generate(feats, seed=seed)
    c = Controls()
    cd = ControlledDancer(d, c)
    cd.reset(seed)
    return d, feats, plain, c, cd


def test_the_tempo_control_steps_a_real_dancer_that_much_faster(tmp_path: Path) -> None:
    """``/livedance/control/tempo 1.25`` on a model without a tempo clock: from the next frame
    the model takes 1.25 steps a frame (the dance differs from there, not before); ``0`` steps
    it once a frame again."""
    d, feats, plain, c, cd = steered(tmp_path, 60, seed=2, noise=1)
    first = np.stack([cd.step(f)[0] for f in feats[:20]])
    c.handle(msg(TEMPO, 1.25))
    rest = np.stack([cd.step(f)[0] for f in feats[20:]])
    np.testing.assert_array_equal(first, plain[:20])
    assert d.tempo_rate == 1.25 and d._clock.steps == 40 * 1.25
    assert not np.allclose(rest, plain[20:])
    c.handle(msg(TEMPO, 0))
    cd.step(feats[0])
    assert d.fixed_tempo is None and d.tempo_rate == 1.0


def test_a_bundle_applies_every_message_once_before_the_next_step() -> None:
    b = OscBundleBuilder(IMMEDIATELY)
    for m in (OscMessageBuilder(TEMPERATURE), OscMessageBuilder(RESET)):
        if m.address == TEMPERATURE:
            m.add_arg(0.25)
        b.add_content(m.build())
    c = Controls()
    c.handle(b.build().dgram)
    d = FakeDancer()
    cd = ControlledDancer(d, c)
    cd.step(1)
    cd.step(2)
    assert d.temperature == 0.25 and d.resets == [None] and c.counts.applied == 2


def test_controls_steer_a_real_sampling_dancer(tmp_path: Path) -> None:
    d, feats, first, c, cd = steered(tmp_path, 40, seed=3, noise=0)
    for f in feats[:20]:
        cd.step(f)
    c.handle(msg(RESET, 3))  # start over: the same dance again
    again = np.stack([cd.step(f)[0] for f in feats])
    np.testing.assert_array_equal(again, first)
    c.handle(msg(TEMPERATURE, 0.0))
    cd.step(feats[0])
    assert d.temperature == 0.0 and cd.temperature == 0.0


def test_server_listens_on_localhost_only_and_survives_garbage() -> None:
    port = free_udp_port()
    server = ControlServer(port)
    try:
        assert server.sock.getsockname() == ("127.0.0.1", port)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for dgram in (b"\x00\xff junk", msg("/nope"), msg(TEMPERATURE, 0.3)):
                s.sendto(dgram, ("127.0.0.1", port))
        deadline = time.monotonic() + 5
        while server.controls.counts.received < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        c = server.controls.counts
        assert (c.received, c.bad, c.unknown, c.applied) == (3, 1, 1, 1)
        with pytest.raises(DeviceError, match=f"127.0.0.1:{port}"):
            ControlServer(port)  # taken: one clear error
    finally:
        server.close()


@pytest.mark.slow
def test_session_with_a_control_port(tmp_path: Path, capsys) -> None:
    from livedance.audio.playback import SilentPlayback
    from livedance.run.session import HoldUntilHeard, SessionOptions, run_session

    port, osc_port = free_udp_port(), free_udp_port()
    model = tiny_checkpoint(tmp_path / "m.pt", model_args=SAMPLING)
    audio = music(3.0, 22050)
    opts = SessionOptions(
        targets=[OscTarget("127.0.0.1", osc_port)],
        headless=True, model=model, status=False, warmup=0.0, seed=5, temperature=0.5,
        control_port=port,
    )  # fmt: skip

    def source(dancer):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(msg(TEMPERATURE, 0.2), ("127.0.0.1", port))
            s.sendto(msg(TEMPO, 0.75), ("127.0.0.1", port))
            s.sendto(b"garbage", ("127.0.0.1", port))
        return SilentPlayback(audio, 22050)

    result = run_session(opts, source, HoldUntilHeard())
    dancer = result.session.dancer
    assert dancer.temperature == pytest.approx(0.2) and dancer._seed == 5
    assert dancer.fixed_tempo == pytest.approx(0.75) and dancer.tempo_rate == pytest.approx(0.75)
    assert "1 of 3 messages ignored (1 bad, 0 unknown)" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["live", "--control-port", "0"], "--control-port"),
        (["live", "--control-port", "70000"], "--control-port"),
        (["live", "--temperature", "-1"], "--temperature"),
        (["play", "x.wav", "--temperature", "nan"], "--temperature"),
        (["replay", "x.wav", "--temperature", "11"], "--temperature"),
        (["play", "x.wav", "--seed", "-2"], "--seed"),
        (["live", "--tempo-rate", "0.3"], "--tempo-rate"),
        (["play", "x.wav", "--tempo-rate", "nan"], "--tempo-rate"),
        (["replay", "x.wav", "--tempo-rate", "3"], "--tempo-rate"),
    ],
)
def test_bad_control_flags_are_one_line_errors(args, words, capsys) -> None:
    from livedance.cli.main import main

    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("livedance: error:") and words in err[0], err


def test_replay_seed_and_temperature(tmp_path: Path) -> None:
    from helpers import write_wav

    from livedance.cli.main import main

    song = write_wav(tmp_path / "s.wav", music(4.0, 22050), 22050)
    model = tiny_checkpoint(tmp_path / "m.pt", model_args=SAMPLING)

    def replay(name: str, *extra: str) -> np.ndarray:
        out = tmp_path / f"{name}.npz"
        argv = ["replay", str(song), "--model", str(model), "--out", str(out), "--quiet"]
        assert main([*argv, *extra]) == 0
        return np.load(out)["poses"]

    a, b = replay("a", "--seed", "3"), replay("b", "--seed", "3", "--temperature", "1")
    c, cold = replay("c", "--seed", "4"), replay("d", "--temperature", "0")
    np.testing.assert_array_equal(a, b)  # the defaults: temperature 1
    assert np.abs(a - c).mean() > 0 and np.abs(a - cold).mean() > 0


def test_replay_tempo_rate(tmp_path: Path) -> None:
    """``replay --tempo-rate``: as many poses as without it; 1 gives the dance as it is (the
    tiny model has no tempo clock), 0.8 another, with one song and with several (``--jobs``)."""
    from helpers import write_wav

    from livedance.cli.main import main

    songs = [write_wav(tmp_path / f"{n}.wav", music(4.0, 22050), 22050) for n in ("a", "b")]
    model = tiny_checkpoint(tmp_path / "m.pt", model_args=SAMPLING)

    def replay(name: str, *extra: str) -> np.ndarray:
        out = tmp_path / f"{name}.npz"
        argv = ["replay", str(songs[0]), "--model", str(model), "--out", str(out), "--quiet"]
        assert main([*argv, *extra]) == 0
        return np.load(out)["poses"]

    plain, one, slow = (
        replay("p"),
        replay("o", "--tempo-rate", "1"),
        replay("s", "--tempo-rate", "0.8"),
    )
    np.testing.assert_array_equal(plain, one)
    assert slow.shape == plain.shape and np.abs(slow - plain).mean() > 0
    out = tmp_path / "batch"
    out.mkdir()
    argv = ["replay", *map(str, songs), "--model", str(model), "--out-dir", str(out), "--quiet"]
    assert main([*argv, "--tempo-rate", "0.8", "--jobs", "2"]) == 0
    np.testing.assert_array_equal(np.load(out / "a.npz")["poses"], slow)


@pytest.mark.skipif(not DETERMINISTIC_MODEL.is_file(), reason="paper model not present")
def test_a_genre_sent_to_a_real_model_is_taken_or_counted_never_fatal() -> None:
    """The default model takes ``/livedance/control/genre rumba`` from the next frame (its steady
    reading then names the rumba) and ``auto`` back; the paper's model, without a genre reading,
    counts it as bad and dances on."""
    feats = np.zeros((30, 28), np.float32)
    c = Controls()
    shipped = ControlledDancer(load_dancer(SAMPLING_MODEL), c)
    c.handle(msg(GENRE, "rumba"))
    shipped.run(feats)
    assert shipped.fixed_genre == "R" and shipped.genre_heard[0] == shipped.genres.index("R")
    c.handle(msg(GENRE, "auto"))
    shipped.run(feats[:1])
    assert shipped.fixed_genre is None and (c.counts.applied, c.counts.bad) == (2, 0)
    c = Controls()
    paper = ControlledDancer(load_dancer(DETERMINISTIC_MODEL), c)
    c.handle(msg(GENRE, "waltz"))
    joints, _ = paper.step(feats[0])
    assert np.isfinite(joints).all() and paper.fixed_genre is None
    assert (c.counts.applied, c.counts.bad) == (0, 1)
