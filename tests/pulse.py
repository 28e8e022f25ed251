"""A virtual microphone for tests and benchmarks: a private PulseAudio server whose null sink's
monitor is the default source, so whatever ``paplay`` plays into ``virt`` is what PortAudio's
``pulse`` device records."""

from __future__ import annotations

import os
import select
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

TOOLS = ("pulseaudio", "pactl", "paplay", "parec")
# The null sink renders in chunks as long as the latency its player asks for; paplay's default
# (about 2 s of buffer) makes the monitor deliver audio in bursts tens of ms late. A short
# latency makes the virtual microphone deliver steadily, like a sound card's input.
PLAY_LATENCY_MS = 10


def missing_tools() -> list[str]:
    return [t for t in TOOLS if shutil.which(t) is None]


def write_playlist(songs: Sequence[Path], path: Path, seconds: float) -> Path:
    """Decode ``songs`` one after the other into one mono 16-bit WAV of ``seconds`` (looping).

    One file played once keeps the sound server from pausing and restarting between songs.
    """
    import wave

    import numpy as np

    from livedance.audio.decode import iter_audio_blocks, mixdown

    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        written, rate = 0, None
        while True:
            for song in songs:
                for block, sr in iter_audio_blocks(song):
                    if rate is None:
                        rate = sr
                        w.setframerate(sr)
                    if sr != rate:
                        break  # a song at another rate: skip it
                    mono = np.clip(mixdown(block), -1, 1)
                    need = int(seconds * rate) - written
                    mono = mono[:need]
                    w.writeframes((mono * 32767).astype("<i2").tobytes())
                    written += len(mono)
                    if written >= int(seconds * rate):  # need is 0 from here on
                        return path


class VirtualMic:
    """Starts ``pulseaudio`` in a temporary runtime directory; ``env`` points clients at it.

    Processes that use it (PortAudio reads the environment when sounddevice is imported) must be
    started with ``env``: in practice, subprocesses.
    """

    def __init__(self, runtime_dir: Path | None = None) -> None:
        self._tmp = None
        if runtime_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="livedance-pulse-")
            runtime_dir = Path(self._tmp.name)
        self.runtime_dir = Path(runtime_dir)
        self.runtime_dir.mkdir(parents=True, exist_ok=True)
        os.chmod(self.runtime_dir, 0o700)
        self.env = dict(os.environ)
        self.env["XDG_RUNTIME_DIR"] = str(self.runtime_dir)
        self.env["PULSE_SERVER"] = f"unix:{self.runtime_dir / 'pulse' / 'native'}"
        self.env.pop("PULSE_SINK", None)
        self.env.pop("PULSE_SOURCE", None)
        self._player: threading.Thread | None = None
        self._proc: subprocess.Popen | None = None
        self._stop = threading.Event()

    def _run(self, *cmd: str, timeout: float = 10.0) -> subprocess.CompletedProcess:
        return subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=timeout)

    def start(self) -> VirtualMic:
        r = self._run(
            "pulseaudio", "-n", "--daemonize=yes", "--exit-idle-time=-1",
            "-L", "module-native-protocol-unix",
            "-L", "module-null-sink sink_name=virt",
        )  # fmt: skip
        if r.returncode != 0:
            raise RuntimeError(f"pulseaudio did not start: {r.stderr.strip()}")
        deadline = time.monotonic() + 10
        while self._run("pactl", "info").returncode != 0:
            if time.monotonic() > deadline:
                raise RuntimeError("pulseaudio started but does not answer pactl")
            time.sleep(0.1)
        r = self._run("pactl", "set-default-source", "virt.monitor")
        if r.returncode != 0:
            raise RuntimeError(f"cannot select virt.monitor: {r.stderr.strip()}")
        return self

    def play(self, songs: Sequence[Path], *, loop: bool = False) -> None:
        """Play ``songs`` one after the other into the null sink (in the background)."""
        self.stop_playing()
        self._stop.clear()

        def player() -> None:
            while not self._stop.is_set():
                for song in songs:
                    if self._stop.is_set():
                        return
                    self._proc = subprocess.Popen(
                        ["paplay", f"--latency-msec={PLAY_LATENCY_MS}", "-d", "virt", str(song)],
                        env=self.env,
                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                    )  # fmt: skip
                    self._proc.wait()
                if not loop:
                    return

        self._player = threading.Thread(target=player, name="paplay", daemon=True)
        self._player.start()

    def first_audio(self, timeout: float = 10.0) -> float | None:
        """When the sink's monitor delivers audio to a new recorder (``parec``, the sound
        server's own client): the monotonic time of its first bytes, or None within ``timeout``.

        A freshly loaded null sink delivers nothing to any recorder for about 2 s (measured
        here: ``parec`` started at the reload got its first bytes 1.92-1.95 s later, one started
        3 s after it at once), so this, not the reload, is when the audio is back.
        """
        proc = subprocess.Popen(
            ["parec", "--device=virt.monitor", "--raw", "--format=s16le", "--channels=1",
             "--rate=22050", f"--latency-msec={PLAY_LATENCY_MS}"],
            env=self.env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            ready, _, _ = select.select([proc.stdout], [], [], timeout)
            return time.monotonic() if ready else None
        finally:
            proc.kill()
            proc.wait()

    def stop_playing(self) -> None:
        self._stop.set()
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=5)
        if self._player is not None:
            self._player.join(timeout=5)
        self._player = None
        self._proc = None

    def close(self) -> None:
        self.stop_playing()
        self._run("pulseaudio", "--kill")  # the daemon of this runtime directory only
        # --kill only signals the daemon: it may still be writing its runtime directory
        deadline = time.monotonic() + 5
        while self._run("pulseaudio", "--check").returncode == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        if self._tmp is not None:
            for _ in range(50):  # and the last files it writes as it exits may come after that
                try:
                    self._tmp.cleanup()
                    break
                except OSError:
                    time.sleep(0.1)
            else:
                self._tmp.cleanup()

    def __enter__(self) -> VirtualMic:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
