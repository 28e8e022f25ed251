"""The live performer end to end: a virtual microphone plays a song, ``livedance live --headless``
dances to it, a third-party OSC receiver (oscdump) and a raw UDP socket receive the poses.

One ~23 s run (with a 500 ms worker stall in the middle) serves every check of the stream; the
error cases run the real CLI and expect one clear sentence and exit status 2.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import UdpCollector, free_udp_port, tiny_checkpoint
from pulse import VirtualMic, missing_tools

from livedance.model import DEFAULT_MODEL
from livedance.run.stats import Histogram

REPO = Path(__file__).resolve().parents[1]
DURATION = 22.0  # seconds of audio the live run covers
STALL_AT, STALL_S = 12.0, 0.5  # the worker is held this long at this audio time
FPS = 25.0


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    return tiny_checkpoint(tmp_path_factory.mktemp("model") / "tiny.pt")


@pytest.fixture(scope="module")
def live_model(tiny_model: Path) -> Path:
    """The shipped model when it is there, else the tiny one (the pipeline is the same)."""
    return DEFAULT_MODEL if DEFAULT_MODEL.is_file() else tiny_model


@pytest.fixture(scope="module")
def mic(song: Path):
    if missing_tools():
        pytest.skip(f"PulseAudio tools missing: {', '.join(missing_tools())}")
    with VirtualMic() as m:
        yield m


def livedance(args: list[str], env: dict, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "livedance", "live", *args], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=timeout)  # fmt: skip


# -- fixed-memory percentiles ------------------------------------------------------------------


@pytest.mark.parametrize(
    "values",
    [
        np.linspace(0.001, 0.010, 1000),
        np.random.default_rng(0).lognormal(np.log(0.004), 0.5, 5000),
        np.array([0.0025] * 99 + [0.5]),
    ],
)
def test_histogram_percentiles_match_numpy(values: np.ndarray) -> None:
    h = Histogram()
    for v in values:
        h.add(float(v))
    for q in (50, 99):
        exact = np.percentile(values, q, method="inverted_cdf")
        assert h.percentile(q) == pytest.approx(exact, rel=0.003)
    assert h.count == len(values) and h.max == values.max()


def test_histogram_empty_is_nan() -> None:
    assert np.isnan(Histogram().percentile(50))


# -- one live run on the virtual microphone ----------------------------------------------------


@pytest.fixture(scope="module")
def live_run(mic: VirtualMic, song: Path, live_model: Path, tmp_path_factory):
    if shutil.which("oscdump") is None:
        pytest.skip("oscdump (liblo-tools) not installed")
    out_dir = tmp_path_factory.mktemp("live")
    port = free_udp_port()
    dump_path = out_dir / "oscdump.txt"
    with open(dump_path, "w") as dump_file:  # a file, not a pipe: oscdump never blocks on it
        dump = subprocess.Popen(["oscdump", "-L", str(port)], stdout=dump_file)
    raw = UdpCollector()
    mic.play([song])
    try:
        time.sleep(0.3)
        r = livedance(
            ["--headless", "--device", "pulse", "--model", str(live_model),
             "--osc", f"127.0.0.1:{port}", "--osc", f"127.0.0.1:{raw.port}",
             "--duration", str(DURATION), "--stall", f"{STALL_AT}:{STALL_S}",
             "--summary", str(out_dir / "summary.json")],
            mic.env, timeout=120,
        )  # fmt: skip
        time.sleep(0.3)
    finally:
        mic.stop_playing()
        dump.terminate()
        dump.wait(timeout=10)
        raw.close()
    dump_out = dump_path.read_text()
    assert r.returncode == 0, r.stderr
    summary = json.loads((out_dir / "summary.json").read_text())
    lines = [ln.split() for ln in dump_out.splitlines() if ln.strip()]
    return {
        "result": r,
        "summary": summary,
        "lines": lines,
        "raw": raw.datagrams,
        "model": live_model,
    }


def by_address(lines: list[list[str]], address: str) -> list[list[str]]:
    """oscdump lines (timetag, address, types, args...) for one address."""
    return [ln for ln in lines if ln[1] == address]


@pytest.mark.slow
def test_live_run_summary(live_run) -> None:
    s = live_run["summary"]
    st = s["stats"]
    assert s["stopped_by"] == "duration" and s["device"] == "pulse" and s["samplerate"] == 22050
    assert st["audio_time"] == pytest.approx(DURATION)
    # Every frame of the 22 s is accounted for: sent or skipped, 25 per second of audio.
    assert st["frames"] + st["skipped"] == DURATION * FPS
    assert s["last_frame"] == DURATION * FPS - 1
    assert st["dropped"] == 0  # the capture queue holds seconds: a 0.5 s stall drops nothing
    assert st["beats"] > 10  # a cha-cha: aubio finds its beat
    # It is live: the audio cannot arrive faster than it plays.
    assert s["wall_s"] >= 0.95 * DURATION
    # Human-readable summary on stdout, status lines on stderr.
    out = live_run["result"].stdout
    assert "frames sent" in out and "latency ms" in out
    assert "fps | frames" in live_run["result"].stderr
    if live_run["model"] == DEFAULT_MODEL:  # ... with the genre heard and the dancer's tempo
        assert re.search(r" \| hears (cha-cha|rumba|tango|waltz) \d\.\d\d, tempo 1\.00x",
                         live_run["result"].stderr)  # fmt: skip


@pytest.mark.slow
def test_oscdump_receives_addresses_and_types(live_run) -> None:
    lines = live_run["lines"]
    meta = by_address(lines, "/livedance/meta")
    # first, then once a second for receivers that start late (docs/osc.md)
    assert lines[0][1] == "/livedance/meta" and DURATION - 2 <= len(meta) <= DURATION + 2
    assert meta[0][2] == "siisif" + "s" * 23 and meta[0][3:6] == ['"dwm23"', "23", "3"]
    expected = {
        "/livedance/frame": "if",
        "/livedance/pose": "f" * 69,
        "/livedance/root": "fff",
        "/livedance/beat": "if",
        "/livedance/dancer": "fif",
        "/livedance/stats": "iiiiiffffii" + "ii",  # ... then errors of the two targets
    }
    for address, types in expected.items():
        found = by_address(lines, address)
        assert found, address
        assert {ln[2] for ln in found} == {types}, address
        assert all(len(ln) == 3 + len(types) for ln in found), address
    joints = {ln[1] for ln in lines if ln[1].startswith("/livedance/joint/")}
    assert len(joints) == 23
    assert {ln[2] for ln in lines if ln[1] in joints} == {"fff"}
    # No strings anywhere but the meta message and the genre names beside it.
    strings = ("/livedance/meta", "/livedance/genres")
    assert all("s" not in ln[2] for ln in lines if ln[1] not in strings)
    # Every frame carries all 23 joints.
    n_frames = len(by_address(lines, "/livedance/frame"))
    assert sum(ln[1] in joints for ln in lines) == 23 * n_frames
    assert n_frames == live_run["summary"]["stats"]["frames"]
    # Stats once a second of audio.
    assert abs(len(by_address(lines, "/livedance/stats")) - DURATION) <= 1
    # What the dancer follows on every frame; the default model names the genres it hears.
    dancer = by_address(lines, "/livedance/dancer")
    assert len(dancer) == n_frames
    if live_run["model"] == DEFAULT_MODEL:
        genres = by_address(lines, "/livedance/genres")
        assert len(genres) == len(meta)
        assert {tuple(ln[2:]) for ln in genres} == {
            ("ssss", '"cha-cha"', '"rumba"', '"tango"', '"waltz"')
        }
        heard, weight = [int(ln[4]) for ln in dancer], [float(ln[5]) for ln in dancer]
        assert all(0 <= g < 4 for g in heard) and all(0 < w <= 1 for w in weight)
        assert weight[0] < 0.05 < 0.25 < weight[-1]  # the steady reading fills over the seconds
        assert {float(ln[3]) for ln in dancer} == {1.0}  # 22 s: the tempo clock reads from 20 s


@pytest.mark.slow
def test_frame_indices_and_audio_time(live_run) -> None:
    frames = by_address(live_run["lines"], "/livedance/frame")
    idx = np.array([int(ln[3]) for ln in frames])
    t = np.array([float(ln[4]) for ln in frames])
    np.testing.assert_allclose(t, idx / FPS, atol=1e-5)  # pose k <-> audio time k / fps
    # the first frames may be skipped as late on a busy machine (counted like any other skip)
    assert idx[0] <= 5 and idx[-1] == DURATION * FPS - 1
    steps = np.diff(idx)
    assert (steps >= 1).all()
    assert int(idx[0] + (steps - 1).sum()) == live_run["summary"]["stats"]["skipped"]
    assert (steps == 1).mean() > 0.97  # by one, except where frames were skipped


@pytest.mark.slow
def test_stall_is_recovered_by_skipping(live_run) -> None:
    st = live_run["summary"]["stats"]
    frames = by_address(live_run["lines"], "/livedance/frame")
    idx = np.array([int(ln[3]) for ln in frames])
    gaps = np.flatnonzero(np.diff(idx) > 1)
    # The frames of the stall were skipped: a gap right after STALL_AT ...
    stall = int(STALL_AT * FPS)
    at_stall = [g for g in gaps if idx[g] <= stall + 2 and idx[g + 1] > stall]
    assert at_stall, f"no skipped frames after the stall at frame {stall}: gaps at {idx[gaps]}"
    missed = idx[at_stall[0] + 1] - idx[at_stall[0]] - 1
    assert 0.5 * STALL_S * FPS <= missed <= 2 * STALL_S * FPS
    assert st["skipped"] >= missed
    # ... and the stream went on, one by one, to the end.
    after = idx[at_stall[0] + 1 :]
    assert (np.diff(after) == 1).mean() > 0.97 and after[-1] == DURATION * FPS - 1
    # Memory stayed flat through it.
    s = live_run["summary"]
    assert s["rss_end_mb"] - s["rss_start_mb"] < 20


@pytest.mark.slow
def test_poses_move(live_run) -> None:
    poses = np.array(
        [[float(v) for v in ln[3:]] for ln in by_address(live_run["lines"], "/livedance/pose")]
    )
    assert poses.shape[1] == 69 and np.isfinite(poses).all()
    assert poses.std(axis=0).mean() > 0.005  # metres: the joints travel
    changed = np.abs(np.diff(poses, axis=0)).max(axis=1) > 1e-5
    assert changed.mean() > 0.9  # a new pose nearly every frame, not a frozen one
    beats = [int(ln[3]) for ln in by_address(live_run["lines"], "/livedance/beat")]
    assert len(beats) > 10 and all(b > a for a, b in zip(beats, beats[1:]))
    bpm = [float(ln[4]) for ln in by_address(live_run["lines"], "/livedance/beat")]
    assert 40 < np.median(bpm) < 250


@pytest.mark.slow
def test_every_target_gets_every_frame_in_small_datagrams(live_run) -> None:
    from pythonosc.osc_bundle import OscBundle

    raw = live_run["raw"]
    assert raw and max(len(d) for d in raw) <= 1472
    frames = [m.params[0] for d in raw for m in OscBundle(d) if m.address == "/livedance/frame"]
    dumped = [int(ln[3]) for ln in by_address(live_run["lines"], "/livedance/frame")]
    assert frames == dumped


def run_until_signal(args: list[str], env: dict, sig: int, after: float = 2.0):
    """Start ``livedance live``, send ``sig`` once the status line passed ``after`` s of audio."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "livedance", "live", *args], cwd=REPO, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        for line in proc.stderr:  # status lines, once a second of audio
            if line.startswith("audio") and float(line.split()[1]) >= after:
                break
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, out, err


@pytest.mark.slow
def test_sigterm_stops_cleanly(mic, tiny_model, tmp_path) -> None:
    # 2.5 s of audio: on a busy machine the first 2 s may lose a frame or two to skipping
    rc, out, err = run_until_signal(
        ["--headless", "--device", "pulse", "--model", str(tiny_model),
         "--osc", f"127.0.0.1:{free_udp_port()}", "--summary", str(tmp_path / "s.json")],
        mic.env, signal.SIGTERM, after=2.5,
    )  # fmt: skip
    assert rc == 0, err
    assert "stopped by interrupt" in out and "Traceback" not in err
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["stopped_by"] == "interrupt" and s["stats"]["frames"] >= 2 * FPS


@pytest.fixture
def xvfb_display():
    """A private X server; Xvfb picks a free display number itself (-displayfd)."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen([exe, "-displayfd", str(write_fd), "-screen", "0", "640x480x24",
                             "-nolisten", "tcp"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    os.close(write_fd)
    try:
        with os.fdopen(read_fd) as pipe:
            number = pipe.readline().strip()
        assert number.isdigit(), f"Xvfb did not start (exit code {proc.poll()})"
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


@pytest.mark.slow
def test_window_mode_draws_and_stops_on_ctrl_c(mic, song, tiny_model, xvfb_display, tmp_path):
    env = dict(mic.env, DISPLAY=xvfb_display)
    env.pop("WAYLAND_DISPLAY", None)
    mic.play([song])
    try:
        rc, out, err = run_until_signal(
            ["--device", "pulse", "--model", str(tiny_model),
             "--osc", f"127.0.0.1:{free_udp_port()}", "--summary", str(tmp_path / "s.json")],
            env, signal.SIGINT, after=4.0,
        )  # fmt: skip
    finally:
        mic.stop_playing()
    assert rc == 0, err
    assert "stopped by interrupt" in out and "frames drawn per second" in out
    assert "Traceback" not in err
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["stopped_by"] == "interrupt" and s["stats"]["frames"] >= 3 * FPS
    assert s["window_fps"] * s["wall_s"] > 10  # the window drew frames all along


# -- errors a user can cause: one sentence, exit 2 ---------------------------------------------


def no_sound_env(tmp_path: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PULSE", "XDG_RUNTIME"))}
    env.update(PULSE_SERVER=f"unix:{tmp_path}/none", XDG_RUNTIME_DIR=str(tmp_path))
    return env


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--osc", "127.0.0.1:70000"], "port 70000, outside the range 1..65535"),
        (["--osc", "studio:osc"], "not a number in 1..65535"),
        (["--osc", "no-such-host.invalid:9000"], "cannot resolve host"),
        (["--osc", "255.255.255.255:9000"], "broadcast address: pass --broadcast"),
        (["--headless", "--duration", "0"], "--duration 0 must be positive"),
    ],
)
def test_user_errors_found_before_audio(args, words, capsys) -> None:
    from livedance.cli.main import main

    assert main(["live", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("livedance: error:") and words in err[0], err


@pytest.mark.parametrize(
    ("args", "sound", "words"),
    [
        (["--headless"], False, "no audio input device found"),
        (["--headless", "--device", "no-such-mic"], True, "no input device matches 'no-such-mic'"),
        (["--device", "pulse", "--model", "TINY"], True, "--headless"),  # no display
        (["--headless", "--device", "pulse", "--model", "missing.pt"], True, "does not exist"),
    ],
)
def test_user_errors_with_audio_devices(args, sound, words, mic, tiny_model, tmp_path) -> None:
    # A subprocess each: PortAudio reads the sound server's environment once, at import.
    env = dict(mic.env) if sound else no_sound_env(tmp_path)
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    args = [str(tiny_model) if a == "TINY" else a for a in args]
    r = livedance(args, env)
    assert r.returncode == 2
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("livedance: error:")]
    assert len(errors) == 1 and words in errors[0], r.stderr
    assert "Traceback" not in r.stderr
