"""Real-time playback: ``livedance play`` through a real PulseAudio output, and ``--silent``.

The OSC frames must arrive at the pace of the sound: frame k about k / fps after frame 0.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import UdpCollector, one_error_line, tiny_checkpoint
from pulse import VirtualMic, missing_tools

from livedance.audio.decode import load_audio

REPO = Path(__file__).resolve().parents[1]
SECONDS = 6.0


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    from livedance.model import DEFAULT_MODEL

    if DEFAULT_MODEL.is_file():
        return DEFAULT_MODEL
    return tiny_checkpoint(tmp_path_factory.mktemp("m") / "tiny.pt")


def play(args: list[str], env=None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "livedance", "play", *args], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=timeout)  # fmt: skip


def check_pace(frames: list[tuple[float, int, float]]) -> None:
    """Every frame once, in order, at the pace of the sound (never ahead of it)."""
    assert len(frames) == SECONDS * 25
    idx = np.array([f[1] for f in frames])
    assert (np.diff(idx) == 1).all() and idx[0] == 0
    arrival = np.array([f[0] for f in frames])
    drift = (arrival - arrival[0]) - idx / 25.0  # 0 when the poses follow the sound exactly
    assert drift.min() > -0.05, "a pose went out before its music was played"
    # Paced one by one at 25 fps, not sent in bursts. (An output underrun on a loaded machine
    # delays the sound, and the poses with it, so a few gaps are longer.)
    steps = np.diff(arrival)
    assert np.mean(np.abs(steps - 0.04) < 0.025) > 0.8, np.round(steps, 3)
    assert arrival[-1] - arrival[0] >= (len(frames) - 1) / 25 - 0.05


@pytest.mark.slow
def test_play_through_pulseaudio_output(song, model, tmp_path):
    if missing_tools():
        pytest.skip(f"PulseAudio tools missing: {', '.join(missing_tools())}")
    rx = UdpCollector()
    heard = tmp_path / "heard.wav"
    with VirtualMic() as server:
        # What the sink plays is recorded from its monitor: the song must really be heard.
        rec = subprocess.Popen(["parecord", "-d", "virt.monitor", "--file-format=wav",
                                str(heard)], env=server.env)  # fmt: skip
        try:
            r = play([str(song), "--start", "40", "--duration", str(SECONDS), "--headless",
                      "--quiet", "--output", "pulse", "--model", str(model),
                      "--osc", f"127.0.0.1:{rx.port}"], env=server.env)  # fmt: skip
        finally:
            time.sleep(0.2)
            rx.close()
            rec.terminate()
            rec.wait(timeout=10)
    assert r.returncode == 0, r.stderr
    assert f"{SECONDS * 25:.0f} poses sent" in r.stdout and "'pulse'" in r.stdout, r.stdout
    check_pace(rx.frames())
    x, _ = load_audio(heard)
    assert np.sqrt((x**2).mean()) > 0.01  # the music went through the output device


@pytest.mark.slow
def test_play_silent_runs_at_real_time(song, model):
    rx = UdpCollector()
    t0 = time.monotonic()
    try:
        r = play([str(song), "--duration", str(SECONDS), "--headless", "--silent", "--quiet",
                  "--model", str(model), "--osc", f"127.0.0.1:{rx.port}",
                  "--tempo-rate", "0.8", "--genre", "rumba"])  # fmt: skip
    finally:
        time.sleep(0.2)
        rx.close()
    assert r.returncode == 0, r.stderr
    assert time.monotonic() - t0 >= SECONDS
    check_pace(rx.frames())  # a rate set by hand steps the model, not the frames
    rates = {round(args[0], 6) for _, _, args in rx.messages("/livedance/dancer")}
    assert rates == {0.8}  # from the first frame (a float32 on the wire)
    heard = [args[1] for _, _, args in rx.messages("/livedance/dancer")]
    assert heard[-1] == 1 and set(heard) <= {-1, 1}  # the rumba set by hand (--genre), only it
    # even pacing, not bursts at block arrivals (benchmarks/bench_play.py measures it long)
    gaps = np.diff([f[0] for f in rx.frames()])
    # nine frames in ten 40 +/- 5 ms apart (a busy machine delays a few)
    assert np.percentile(gaps, 90) <= 0.045 and np.percentile(gaps, 10) >= 0.035, np.round(gaps, 3)


def test_play_without_output_device_says_so(song, tmp_path):
    env = {
        "PATH": "/usr/bin:/bin",
        "HOME": str(tmp_path),
        "XDG_RUNTIME_DIR": str(tmp_path),
        "PULSE_SERVER": f"unix:{tmp_path}/none",
    }  # no sound server, no sound card
    r = play([str(song), "--headless"], env=env)
    assert "no audio output device" in one_error_line(r) and "--silent" in r.stderr
