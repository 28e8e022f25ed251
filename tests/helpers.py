"""What tests (and benchmarks/bench_live.py) share: the CLI runner, the one-line error check,
WAV writing and test music, the tiny checkpoint factory, and UDP collectors for OSC.

Tests import from here, never from each other.
"""

from __future__ import annotations

import importlib.util
import socket
import struct
import subprocess
import sys
import threading
import time
import wave
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA_DIR = REPO.parent / "shared" / "data" / "dwm"


# -- the command line --------------------------------------------------------------------------


def run_cli(
    *args: str, env: dict | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """``python -m livedance ARGS`` from the repository root, output captured as text."""
    return subprocess.run([sys.executable, "-m", "livedance", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)  # fmt: skip


def load_script(name: str):
    """The study script ``models/<name>.py`` as a module (its ``main`` does not run)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "models" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def one_error_line(r: subprocess.CompletedProcess) -> str:
    """Exit code 2, no traceback and exactly one ``livedance: error:`` line, which is returned."""
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("livedance: error:")]
    assert len(lines) == 1, r.stderr
    return lines[0]


# -- audio -------------------------------------------------------------------------------------


def write_wav(path: Path, samples: np.ndarray, rate: int) -> Path:
    """Write int16 PCM WAV; samples (n,) or (n, channels) float in [-1, 1] or int16."""
    a = np.asarray(samples)
    if a.dtype.kind == "f":
        a = (np.clip(a, -1, 1) * 32767).astype(np.int16)
    a = a.reshape(len(a), -1)
    with wave.open(str(path), "wb") as w:
        w.setnchannels(a.shape[1])
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(a.astype("<i2").tobytes())
    return path


def music(seconds: float, rate: int, channels: int = 1, seed: int = 0) -> np.ndarray:
    """A deterministic beat-and-chord signal (n, channels) float32 for tests."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate)) / rate
    beat = np.exp(-30 * (t % 0.5)) * rng.standard_normal(len(t)) * 0.5
    chord = sum(0.1 * np.sin(2 * np.pi * f * t) for f in (220.0, 277.2, 329.6))
    x = (beat + chord).astype(np.float32)
    return np.repeat(x[:, None], channels, axis=1)


# -- models ------------------------------------------------------------------------------------


def tiny_checkpoint(
    path: Path, arch: str = "lstm-sa", seed: int = 0, model_args: dict | None = None
) -> Path:
    """A small untrained checkpoint made with the real model and checkpoint classes
    (``model_args``: more ``ModelConfig`` arguments, e.g. a mixture head)."""
    import torch

    from livedance.features import FeatureConfig
    from livedance.model.checkpoint import Normalisation, save_checkpoint
    from livedance.model.network import DanceModel, ModelConfig
    from livedance.model.poses import pose_channel_names
    from livedance.skeleton import DWM23

    torch.manual_seed(seed)
    fc = FeatureConfig()
    p = len(pose_channel_names(DWM23))
    cfg = ModelConfig(arch=arch, n_features=fc.dim, pose_dim=p, hidden=16, enc_layers=1,
                      dec_layers=1, lookback=4, **(model_args or {}))  # fmt: skip
    norm = Normalisation(np.zeros(fc.dim, np.float32), np.full(fc.dim, 5.0, np.float32),
                         np.zeros(p, np.float32), np.full(p, 3.0, np.float32))  # fmt: skip
    return save_checkpoint(path, DanceModel(cfg), skeleton=DWM23, feature_config=fc, norm=norm)


# -- OSC over UDP ------------------------------------------------------------------------------


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


SO_TIMESTAMPNS = 35  # Linux's <asm-generic/socket.h>; the socket module does not name it
_TIMESPEC = struct.Struct("@ll")


def _arrival(ancillary: list) -> float:
    """When a datagram reached the socket, on the monotonic clock: the kernel's receive time
    (CLOCK_REALTIME, SO_TIMESTAMPNS) carried over by its age now, so a receiver thread that was
    not scheduled for a while (a busy machine) still notes the true arrival of what it reads
    late; without the stamp, the time it was read."""
    now = time.monotonic()
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            sec, nsec = _TIMESPEC.unpack_from(data)
            return now - max(0.0, time.time() - (sec + nsec * 1e-9))
    return now


class UdpCollector:
    """A local UDP socket on a thread: counts datagrams, their largest size, and keeps them.
    Arrival times are the kernel's (``_arrival``), not when the thread got to them.

    Args:
        keep: keep every datagram with its arrival time (``datagrams``, ``arrivals``); False
            for long benchmark runs that only need ``count`` and ``largest``; or a function of
            the datagram and its arrival saying which to keep (a soak keeps the frames only).
    """

    def __init__(self, keep: bool | Callable[[bytes], bool] = True) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:  # the kernel notes when each datagram came in
            self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            self.stamped = True
        except OSError:
            self.stamped = False
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.keep = keep
        self.count = 0
        self.largest = 0
        self.datagrams: list[bytes] = []
        self.arrivals: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, ancillary, _, _ = self.sock.recvmsg(65536, 64)
            except OSError:
                continue
            now = _arrival(ancillary)
            self.count += 1
            self.largest = max(self.largest, len(data))
            if self.keep is True or (callable(self.keep) and self.keep(data, now)):
                self.datagrams.append(data)
                self.arrivals.append(now)

    def messages(self, address: str | None = None) -> list[tuple[float, str, list]]:
        """(arrival, address, arguments) of every message received (of ``address`` only)."""
        from pythonosc.osc_packet import OscPacket

        out = []
        for when, data in zip(self.arrivals, list(self.datagrams)):
            for m in OscPacket(data).messages:
                if address is None or m.message.address == address:
                    out.append((when, m.message.address, list(m.message.params)))
        return out

    def frames(self) -> list[tuple[float, int, float]]:
        """(arrival, frame index, audio time) of every ``/livedance/frame`` message."""
        return [(t, *params) for t, _, params in self.messages("/livedance/frame")]

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()


# -- a display ---------------------------------------------------------------------------------


class Xvfb:
    """A private X server (``with Xvfb() as display: ...``); it picks a free display number."""

    def __init__(self, screen: str = "640x480x24") -> None:
        self.screen = screen
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> str:
        import os
        import shutil

        exe = shutil.which("Xvfb")
        if exe is None:
            raise RuntimeError("Xvfb is not installed")
        read_fd, write_fd = os.pipe()
        self.proc = subprocess.Popen([exe, "-displayfd", str(write_fd), "-screen", "0",
                                      self.screen, "-nolisten", "tcp"], pass_fds=(write_fd,),
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        os.close(write_fd)
        with os.fdopen(read_fd) as pipe:
            number = pipe.readline().strip()
        if not number.isdigit():
            self.__exit__()
            raise RuntimeError(f"Xvfb did not start (exit code {self.proc.poll()})")
        return f":{number}"

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None:
            self.proc.terminate()
            self.proc.wait(timeout=10)
            self.proc = None
