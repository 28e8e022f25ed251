"""Microphone capture: a sounddevice InputStream whose callback only copies blocks into a queue.

The callback runs on PortAudio's thread and does nothing but copy the block (PortAudio reuses
its buffer), note the block's ADC time, count overflow flags and put the copy on a bounded
queue. Everything else (features, the model, OSC, printing) happens on other threads.

Drop policy: when the queue is full (the consumer stalled for longer than the queue holds, about
``queue_seconds``), the *new* block is dropped and counted in ``Capture.dropped``. Every block
carries the index of its first sample since the stream started, so the consumer sees the gap and
can keep audio time aligned (``livedance.live`` fills it with silence).

Reconnecting (``Capture.reopen``) runs on a thread of the session's own (``run.session``), while
the worker goes on sending held poses; a lock keeps one stream open at a time, so a ``close`` on
the way out waits for an attempt in flight (bounded by ``CLOSE_WAIT_S``) instead of racing it.

Devices are chosen with ``livedance.devices`` (the same rules as ``livedance devices``).
``sounddevice`` (and so PortAudio) is imported on first use, not with this module: the audio
server's environment (``PULSE_SERVER``, ``XDG_RUNTIME_DIR``) is read when PortAudio starts.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from livedance.audio.devices import import_sounddevice, resolve_input_device
from livedance.errors import DeviceError

CLOSE_WAIT_S = 10.0  # close() waits this long for a reopen in flight, then leaves it to close
# Test hook (tests/test_faults.py): seconds every reopen attempt spends with PortAudio shut down,
# as a slow re-initialisation does on a loaded machine (ALSA probing its devices). 0: none.
REOPEN_DELAY_ENV = "LIVEDANCE_TEST_REOPEN_DELAY_S"


@dataclass(frozen=True)
class Block:
    """One captured block, as the callback delivered it."""

    samples: np.ndarray  # (n, channels) float32, a copy
    adc_time: float  # stream-clock time of the block's first sample at the ADC (s)
    arrival: float  # stream-clock time the callback ran (s)
    pos: int  # index of the block's first sample since the stream started


def _alsa_realtime(sd, stream, hostapi: str) -> bool:
    """``PaAlsa_EnableRealtimeScheduling`` for an ALSA stream (not wrapped by sounddevice)."""
    libname = getattr(sd, "_libname", None)
    if hostapi != "ALSA" or not libname:
        return False
    try:
        lib = ctypes.CDLL(libname)  # the library sounddevice loaded: same handle
        enable = lib.PaAlsa_EnableRealtimeScheduling
    except (OSError, AttributeError):
        return False
    enable.argtypes = [ctypes.c_void_p, ctypes.c_int]
    enable.restype = None
    enable(int(sd._ffi.cast("uintptr_t", stream._ptr)), 1)
    return True


class BlockQueue:
    """The reading side of a source: a bounded queue of ``Block`` filled by an audio thread."""

    _queue: queue.Queue

    def read(self, timeout: float | None = None) -> Block | None:
        """The next block, or None if none arrived within ``timeout`` seconds."""
        try:
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def pending(self) -> int:
        """Blocks waiting in the queue."""
        return self._queue.qsize()


class Capture(BlockQueue):
    """Records one input device into a bounded queue of ``Block``.

    Args:
        device: index, part of a name, or None for the default input device.
        channels: channels to record (1: the device or sound server mixes down).
        samplerate: Hz; default ``prefer`` if the device takes it, else the device's own rate.
        prefer: the rate to try first (the feature rate: recording at it skips a resampler and
            its latency; a sound server such as PulseAudio resamples with little delay).
        blocksize: frames per callback; 0 lets PortAudio choose (lowest latency, variable).
        latency: PortAudio's suggested input latency ("low", "high" or seconds).
        queue_seconds: audio the queue holds before new blocks are dropped.
        realtime: ask PortAudio's ALSA host API to run the callback thread with real-time
            scheduling (honoured where the process may, e.g. with an rtprio limit).

    Raises:
        DeviceError: no such input device, or the stream cannot be opened.
    """

    kind = "input"  # what the session calls this source in messages

    def __init__(
        self,
        device: str | int | None = None,
        *,
        channels: int = 1,
        samplerate: float | None = None,
        prefer: int | None = None,
        blocksize: int = 0,
        latency: str | float = "low",
        queue_seconds: float = 4.0,
        realtime: bool = True,
    ) -> None:
        sd = import_sounddevice()
        self.device = resolve_input_device(device)
        self.channels = min(channels, self.device.channels)
        if samplerate is None and prefer is not None:
            try:
                sd.check_input_settings(
                    self.device.index, channels=self.channels, dtype="float32", samplerate=prefer
                )
                samplerate = prefer
            except (sd.PortAudioError, ValueError):
                pass  # the device does not take it: record at its own rate, resample later
        self.samplerate = int(round(samplerate or self.device.default_samplerate))
        # Blocks of a variable-size stream are a few ms; 2 ms is a safe lower bound for sizing.
        block_s = blocksize / self.samplerate if blocksize else 0.002
        self._queue: queue.Queue[Block] = queue.Queue(maxsize=max(8, int(queue_seconds / block_s)))
        self.overflows = 0  # callbacks whose status flagged an input overflow
        self.dropped = 0  # blocks dropped because the queue was full
        self.blocks = 0  # blocks delivered by the callback
        self._pos = 0
        self._settings = {"blocksize": blocksize, "latency": latency}
        self._want_realtime = realtime
        self._lock = threading.Lock()  # one stream at a time: reopen (another thread) vs close
        self._closed = False
        try:
            self._stream = self._open_stream(sd, self.device)
        except (sd.PortAudioError, ValueError) as err:
            raise DeviceError(f"cannot open audio input {self.device.name!r}: {err}") from None
        self.latency = float(self._stream.latency)
        self.realtime = realtime and _alsa_realtime(sd, self._stream, self.device.hostapi)

    def _open_stream(self, sd, device):
        return sd.InputStream(
            samplerate=self.samplerate,
            device=device.index,
            channels=self.channels,
            dtype="float32",
            callback=self._callback,
            **self._settings,
        )

    def _callback(self, indata: np.ndarray, frames: int, time, status) -> None:
        # Runs on PortAudio's thread: copy, stamp, count, enqueue. Nothing else.
        if status.input_overflow:
            self.overflows += 1
        block = Block(indata.copy(), time.inputBufferAdcTime, time.currentTime, self._pos)
        self._pos += frames
        self.blocks += 1
        try:
            self._queue.put_nowait(block)
        except queue.Full:
            self.dropped += 1

    def start(self) -> None:
        self._stream.start()

    @property
    def alive(self) -> bool:
        """Whether the stream still runs (False once PortAudio stopped it: the device is gone)."""
        return not self._stream.closed and bool(self._stream.active)

    def reopen(self) -> bool:
        """After the device went away: open and start a device of the same name, if it is back.

        PortAudio lists devices once, so it is restarted first (this process records from one
        device only). Block positions go on counting; the time away shows as a gap in
        ``adc_time`` (the stream clock goes on across streams). Returns whether the device is
        recording again. Safe to call from a thread other than the one that reads blocks and
        the one that closes: the swap of streams and ``close`` hold one lock; after ``close``
        it opens nothing. The caller must not use the stream (``now``, ``alive``) meanwhile.
        """
        sd = import_sounddevice()
        with self._lock:
            if self._closed:
                return False
            with contextlib.suppress(Exception):
                self._stream.abort()
                self._stream.close()
            try:
                sd._terminate()
                delay = float(os.environ.get(REOPEN_DELAY_ENV) or 0.0)
                if delay > 0:  # the test hook: a slow re-initialisation
                    time.sleep(delay)
                sd._initialize()
                device = resolve_input_device(self.device.name)
                stream = self._open_stream(sd, device)
            except (DeviceError, sd.PortAudioError, ValueError, OSError):
                return False
            try:
                stream.start()
            except (sd.PortAudioError, OSError):
                with contextlib.suppress(Exception):
                    stream.close()
                return False
            self._stream = stream
            self.device = device
            self.latency = float(stream.latency)
            self.realtime = self._want_realtime and _alsa_realtime(sd, stream, device.hostapi)
            if self._closed:  # close() gave up waiting for this attempt: close what it opened
                self._close_stream()
                return False
            return True

    def now(self) -> float:
        """The stream clock (the clock of ``Block.adc_time``), in seconds."""
        return float(self._stream.time)

    def close(self) -> None:
        """Stop and close the stream (idempotent); blocks still queued can be read.

        A reopen in flight on another thread is waited for (up to ``CLOSE_WAIT_S``); past that,
        the attempt closes whatever it opens itself.
        """
        self._closed = True
        if not self._lock.acquire(timeout=CLOSE_WAIT_S):
            return
        try:
            self._close_stream()
        finally:
            self._lock.release()

    def _close_stream(self) -> None:
        if self._stream.closed:
            return
        try:
            self._stream.stop()
        except Exception:  # a stream PortAudio already gave up on (the device gone)
            with contextlib.suppress(Exception):
                self._stream.abort()
        with contextlib.suppress(Exception):
            self._stream.close()

    def __enter__(self) -> Capture:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
