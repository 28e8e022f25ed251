"""A show that survives: one live run on the virtual microphone through real faults.

The schedule (seconds after the first OSC frame): a 2-s SIGSTOP, a 6-s SIGSTOP (longer than the
5 s that used to end the show as a lost device), a 3-s suspend of the sound server's sink, the
sink unloaded (the device goes away) and loaded again, then SIGHUP. Two OSC targets, one of
them absent. A second, short run without ``--reconnect`` shows the device loss ending the show
with one error line and the summary. A third has every reopen attempt slow (the test hook
``LIVEDANCE_TEST_REOPEN_DELAY_S``: PortAudio held shut down for 1.5 s, as a slow
re-initialisation does on a loaded machine): the held poses go on at the frame rate through the
attempts and the sound server's start of the new stream, and SIGTERM during an attempt in flight
ends the show at once, cleanly.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import REPO, UdpCollector, free_udp_port, tiny_checkpoint
from pulse import VirtualMic, missing_tools

from livedance.audio.capture import REOPEN_DELAY_ENV
from livedance.run.live import LiveOptions
from livedance.run.session import STALE_FACTOR

FPS = 25.0
SLOW_REOPEN_S = 1.5  # each reopen attempt of the slow-reopen run (the test hook)


@pytest.fixture(scope="module")
def mic(song):
    if missing_tools():
        pytest.skip(f"PulseAudio tools missing: {', '.join(missing_tools())}")
    with VirtualMic() as m:
        yield m


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    return tiny_checkpoint(tmp_path_factory.mktemp("m") / "tiny.pt")


def pactl(mic: VirtualMic, *args: str) -> str:
    r = subprocess.run(["pactl", *args], env=mic.env, capture_output=True, text=True, timeout=10)
    assert r.returncode == 0, r.stderr
    return r.stdout


def unload_sink(mic: VirtualMic) -> None:
    mods = pactl(mic, "list", "short", "modules")
    pactl(mic, "unload-module", next(ln.split()[0] for ln in mods.splitlines()
                                     if "module-null-sink" in ln))  # fmt: skip


def load_sink(mic: VirtualMic, song) -> None:
    pactl(mic, "load-module", "module-null-sink", "sink_name=virt")
    pactl(mic, "set-default-source", "virt.monitor")
    mic.play([song], loop=True)


def start_live(mic, model, tmp_path, port: int, *extra: str, env=None) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "livedance", "live", "--headless", "--quiet", "--input", "pulse",
         "--model", str(model), "--osc", f"127.0.0.1:{port}", "--osc", f"127.0.0.1:{free_udp_port()}",
         "--summary", str(tmp_path / "summary.json"), *extra],
        cwd=REPO, env=env or mic.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def sink_playing(mic: VirtualMic) -> None:
    """Wait until the player's stream plays into the sink: the audio is back from then."""
    for _ in range(250):
        if pactl(mic, "list", "short", "sink-inputs").strip():
            return
        time.sleep(0.02)


def wait_first_frame(rx: UdpCollector, timeout: float = 60) -> float:
    deadline = time.monotonic() + timeout
    while not rx.frames():
        assert time.monotonic() < deadline, "no OSC frame"
        time.sleep(0.02)
    return time.monotonic()


def back_on_time(
    frames, since: float, keep_from: float, until: float
) -> tuple[float | None, float]:
    """(seconds from ``since`` to the first of 25 frames (one second, consecutive indices) that
    each arrive within 0.1 s of the offset the show keeps afterwards, or None: never; that
    offset, the median from ``keep_from`` to ``until``): the measure of bench_soak.py."""
    after = [(t, k) for t, k, _ in frames if since < t < until]
    keep = float(np.median([t - k / FPS for t, k in after if t > keep_from]))
    for i in range(len(after) - 25):
        run = after[i : i + 25]
        if all(b[1] - a[1] == 1 for a, b in zip(run, run[1:])) and all(
            abs(t - k / FPS - keep) < 0.1 for t, k in run
        ):
            return run[0][0] - since, keep
    return None, keep


def steady_offset(frames: list[tuple[float, int, float]]) -> float:
    """Arrival minus audio time (t - k / fps) of the most timely frame in the second before the
    first fault (1-2 s after the first frame): the stream's own latency, after the sound
    server's start-up backlog (which a starved start can make seconds long) has been played."""
    t0 = frames[0][0]
    return min(t - k / FPS for t, k, _ in frames if t0 + 1.0 < t < t0 + 2.0)


@pytest.fixture(scope="module")
def faulty_run(mic, model, song, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("faults")
    mic.play([song], loop=True)
    time.sleep(0.5)
    rx = UdpCollector()
    proc = start_live(mic, model, tmp, rx.port)
    marks = {}
    try:
        wait_first_frame(rx)
        time.sleep(2.0)
        for name, secs in (("stop2", 2.0), ("stop6", 6.0)):
            marks[name] = time.monotonic()
            proc.send_signal(signal.SIGSTOP)
            time.sleep(secs)
            proc.send_signal(signal.SIGCONT)
            marks[name + "_end"] = time.monotonic()
            time.sleep(2.0)
        pactl(mic, "suspend-sink", "virt", "1")
        time.sleep(3.0)
        pactl(mic, "suspend-sink", "virt", "0")
        time.sleep(2.0)
        marks["unload"] = time.monotonic()
        unload_sink(mic)
        time.sleep(3.0)
        load_sink(mic, song)
        marks["reload"] = time.monotonic()
        marks["audio_back"] = mic.first_audio() or math.inf  # about 2 s later (the server)
        time.sleep(max(0.0, marks["reload"] + 5.0 - time.monotonic()))
        proc.send_signal(signal.SIGHUP)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        time.sleep(0.2)
        rx.close()
    summary = json.loads((tmp / "summary.json").read_text())
    return {"proc": proc, "out": out, "err": err, "rx": rx, "marks": marks, "summary": summary}


@pytest.mark.slow
def test_the_show_survives_and_the_summary_comes(faulty_run):
    r = faulty_run
    assert r["proc"].returncode == 0, r["err"]
    s = r["summary"]
    assert s["stopped_by"] == "interrupt"  # SIGHUP stops like SIGTERM
    st = s["stats"]
    assert st["stalls"] == 2 and 7.0 < st["stalled_s"] < 9.5
    assert st["gaps"] >= 1 and st["outages"] == 1
    assert "Traceback" not in r["err"] and "Expression" not in r["err"]  # no PortAudio noise
    warnings = [ln for ln in r["err"].splitlines() if ln.startswith("livedance: warning:")]
    assert sum("holding the last pose" in w for w in warnings) == 1
    assert sum("is back" in w for w in warnings) == 1


@pytest.mark.slow
def test_after_a_stall_the_backlog_is_dropped_not_burst(faulty_run):
    frames = faulty_run["rx"].frames()
    arrivals = np.array([t for t, _, _ in frames])
    for name in ("stop2", "stop6"):
        end = faulty_run["marks"][name + "_end"]
        burst = int(((arrivals > end) & (arrivals < end + 0.3)).sum())
        # In 0.3 s the frame rate sends 7-8 frames. On top of them SkipLate may send the tail
        # of the stall: the frames of audio recorded under STALE_FACTOR * max_lag (0.4 s) ago,
        # as they trickle in with nothing newer waiting (a fresh clone's busy first run sent
        # 13). The backlog burst this guards against sent 58: every frame of the stall.
        bound = math.ceil(FPS * (0.3 + STALE_FACTOR * LiveOptions.max_lag))
        assert burst <= bound, f"{burst} frames within 0.3 s after {name} (at most {bound})"
        after = [(t, k, a) for t, k, a in frames if t > end + 0.5][:5]
        # resumed at the present: the frames sent then are of audio recorded just now
        ref = steady_offset(frames)
        lag = [(t - k / FPS) - ref for t, k, _ in after]
        assert max(abs(v) for v in lag) < 0.5, lag


@pytest.mark.slow
def test_audio_time_keeps_up_with_the_clock_through_a_suspended_source(faulty_run):
    frames = faulty_run["rx"].frames()
    t1, k1, _ = frames[-1]
    # no audio time lost to the gaps: an unfilled gap loses its 2.5-3 s; a starved process
    # (two test workers on two shared cores) was seen 0.7 s behind at the end
    assert abs((t1 - k1 / FPS) - steady_offset(frames)) < 1.0
    assert faulty_run["summary"]["stats"]["gap_s"] > 2.5


@pytest.mark.slow
def test_receivers_are_fed_while_the_device_is_away(faulty_run):
    m = faulty_run["marks"]
    arrivals = np.array([t for t, _, _ in faulty_run["rx"].frames()])
    away = arrivals[(arrivals > m["unload"] + 1.5) & (arrivals < m["reload"])]
    assert len(away) > 20 and np.diff(away).max() < 0.3  # the last pose, at the frame rate
    assert (arrivals > m["reload"] + 3.0).any()  # dancing again after the device came back


@pytest.mark.slow
def test_on_time_soon_after_the_audio_is_back(faulty_run):
    m = faulty_run["marks"]
    # the reloaded sink gives a recorder its first audio about 2 s after the reload
    assert m["audio_back"] - m["reload"] < 4.0
    since = m["audio_back"]
    back, _ = back_on_time(faulty_run["rx"].frames(), since, since + 1.2, m["reload"] + 5.0)
    # 0.36 s on an idle machine, 0.58-0.91 s beside two training runs: the reopened stream first
    # hands over 0.3-0.4 s of old audio, and the show skips it to the present
    assert back is not None and back < 1.5, back


@pytest.mark.slow
def test_send_errors_are_counted_per_target(faulty_run):
    errors = dict(faulty_run["summary"]["stats"]["target_errors"])
    (live_target, n_live), (absent, n_absent) = list(errors.items())
    assert n_live == 0 and n_absent > 0
    assert f"{absent} {n_absent}" in faulty_run["out"]


@pytest.mark.slow
def test_without_reconnect_a_lost_device_ends_with_one_line_and_the_summary(
    mic, model, song, tmp_path
):
    mic.play([song], loop=True)
    rx = UdpCollector()
    proc = start_live(mic, model, tmp_path, rx.port, "--no-reconnect")
    try:
        wait_first_frame(rx)
        time.sleep(1.0)
        unload_sink(mic)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        rx.close()
        load_sink(mic, song)
    assert proc.returncode == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("livedance: error:")]
    assert len(lines) == 1 and "'pulse'" in lines[0] and "Expression" not in err
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["stopped_by"] == "error" and s["error"] and "frames sent" in out


@pytest.fixture(scope="module")
def slow_reopen_run(mic, model, song, tmp_path_factory):
    """The sink away 2 s and back with every reopen attempt 1.5 s slow; 6 s later away again,
    and SIGTERM 1 s into that outage (the first attempt in flight)."""
    tmp = tmp_path_factory.mktemp("slow")
    mic.play([song], loop=True)
    time.sleep(0.5)
    rx = UdpCollector()
    proc = start_live(
        mic, model, tmp, rx.port, env={**mic.env, REOPEN_DELAY_ENV: str(SLOW_REOPEN_S)}
    )
    marks = {}
    try:
        wait_first_frame(rx)
        time.sleep(2.0)
        marks["unload"] = time.monotonic()
        unload_sink(mic)
        time.sleep(2.0)
        load_sink(mic, song)
        sink_playing(mic)
        marks["reload"] = time.monotonic()
        time.sleep(6.0)
        marks["unload2"] = time.monotonic()
        unload_sink(mic)
        time.sleep(2.5)  # the loss is seen within about a second on a busy machine
        marks["term"] = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
        marks["exit"] = time.monotonic()
    finally:
        if proc.poll() is None:
            proc.kill()
        time.sleep(0.2)
        rx.close()
        load_sink(mic, song)
    summary = json.loads((tmp / "summary.json").read_text())
    return {"proc": proc, "out": out, "err": err, "rx": rx, "marks": marks, "summary": summary}


@pytest.mark.slow
def test_held_poses_go_on_at_the_frame_rate_while_a_reopen_is_slow(slow_reopen_run):
    r, m = slow_reopen_run, slow_reopen_run["marks"]
    frames = r["rx"].frames()
    arrivals = np.array([t for t, _, _ in frames])
    # From the loss to the next loss: held poses through the slow attempts (each 1.5 s with
    # PortAudio down; on the worker they left no pose for that long) and the new stream's
    # start, then the show. No hole over 0.3 s, about 25 a second in every second.
    span = arrivals[(arrivals > m["unload"] + 0.5) & (arrivals < m["unload2"])]
    assert np.diff(span).max() < 0.3, np.diff(span).max()
    for t in np.arange(m["unload"] + 0.5, m["unload2"] - 1.0, 1.0):
        n = int(((span >= t) & (span < t + 1.0)).sum())
        assert 20 <= n <= 30, (t - m["unload"], n)
    index = np.array([k for _, k, _ in frames])
    assert (np.diff(index[(arrivals > m["unload"]) & (arrivals < m["unload2"])]) >= 0).all()
    # during the second outage, until SIGTERM, with the first attempt in flight
    away = arrivals[(arrivals > m["unload2"] + 1.0) & (arrivals < m["term"])]
    assert len(away) >= 25 and np.diff(away).max() < 0.3, (len(away), np.diff(away).max())


@pytest.mark.slow
def test_frames_are_on_time_again_soon_after_the_sink_returns(slow_reopen_run):
    r, m = slow_reopen_run, slow_reopen_run["marks"]
    frames = r["rx"].frames()
    ref = steady_offset(frames)
    # counted from the sink's return (the attempts are slow: the audio's return comes earlier)
    back, keep = back_on_time(frames, m["reload"], m["reload"] + 4.0, m["unload2"])
    assert back is not None
    # The attempt that finds the sink takes 1.5 s (the hook), the sound server's new stream
    # about 2 s to deliver current audio: the show is back within 5 s of the sink's return.
    assert back < 5.0, back
    assert abs(keep - ref) < 0.8  # audio time kept with the clock (to the new stream's start)


@pytest.mark.slow
def test_sigterm_during_a_reopen_in_flight_ends_the_show_cleanly(slow_reopen_run):
    r, m = slow_reopen_run, slow_reopen_run["marks"]
    assert r["proc"].returncode == 0, r["err"]
    assert m["exit"] - m["term"] < 1.5 + SLOW_REOPEN_S + 2.0  # waits for the attempt, no hang
    s = r["summary"]
    assert s["stopped_by"] == "interrupt" and s["stats"]["outages"] == 2
    assert "Traceback" not in r["err"] and "Expression" not in r["err"]
    warnings = [ln for ln in r["err"].splitlines() if ln.startswith("livedance: warning:")]
    assert sum("holding the last pose" in w for w in warnings) == 2
    assert sum("is back" in w for w in warnings) == 1
