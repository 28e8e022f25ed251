"""OSC control input of ``livedance live --control-port PORT``: a performer steers the dancer.

Listens on 127.0.0.1 only (nothing listens unless asked) for:

- ``/livedance/control/temperature f``: the sampling temperature from the next frame on
  (a float or int >= 0; 0 is calm and deterministic, 1 the learnt spread);
- ``/livedance/control/reset [i]``: a fresh dance from the next frame on (model state, root
  back at the origin), with seed ``i`` when given, else the current seed;
- ``/livedance/control/tempo f``: the dance stepped that many times as fast as the training
  songs from the next frame on (0.5 to 2, as ``--tempo-rate``), whatever the tempo clock reads;
  0 gives the clock its reading back (``Dancer.fixed_tempo`` None);
- ``/livedance/control/genre s``: the music's genre set by hand from the next frame on (a name,
  ``cha-cha``, ``rumba``, ``tango`` or ``waltz``, or its code, as ``--genre``); ``auto`` gives
  the music genre estimator its reading back (``Dancer.fixed_genre`` None); a genre the model
  has not (a model without a music genre reading has none) is counted as bad;
- ``/livedance/control/meta``: send ``/livedance/meta`` now (a receiver that just started asks
  for the joint names instead of waiting for the next second).

A datagram that is not OSC, a known address with the wrong arguments and an unknown address are
counted and ignored: nothing a sender does stops the performance. Changes are queued by the
listening thread and applied by the model thread just before its next step
(``ControlledDancer``), so a reset never lands in the middle of a frame.
"""

from __future__ import annotations

import math
import socket
import threading
from dataclasses import dataclass

from livedance.data.dwm import genre_code
from livedance.errors import DeviceError
from livedance.model.clock import fixed_rate

TEMPERATURE = "/livedance/control/temperature"
RESET = "/livedance/control/reset"
META = "/livedance/control/meta"
TEMPO = "/livedance/control/tempo"
GENRE = "/livedance/control/genre"
MAX_TEMPERATURE = 10.0


@dataclass
class ControlCounts:
    received: int = 0  # datagrams
    applied: int = 0  # messages taken
    bad: int = 0  # not OSC, or a known address with unusable arguments
    unknown: int = 0  # OSC messages to other addresses

    @property
    def ignored(self) -> int:
        return self.bad + self.unknown


class Controls:
    """Pending changes, set by the listener, taken by the model thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._temperature: float | None = None
        self._tempo: tuple[bool, float | None] = (False, None)  # (asked, the rate; None: read)
        self._genre: tuple[bool, str | None] = (False, None)  # (asked, the code; None: heard)
        self._reset: tuple[bool, int | None] = (False, None)
        self._meta = False
        self.on_meta = None  # called (model thread) when /livedance/control/meta was asked for
        self.counts = ControlCounts()

    def handle(self, dgram: bytes) -> None:
        """One datagram (a message or a bundle of them); never raises."""
        self.counts.received += 1
        try:
            from pythonosc.osc_packet import OscPacket

            messages = [m.message for m in OscPacket(dgram).messages]
        except Exception:  # noqa: BLE001 - anything malformed is a bad message, never fatal
            self.counts.bad += 1
            return
        for msg in messages:
            self._message(getattr(msg, "address", ""), list(getattr(msg, "params", [])))

    def _message(self, address: str, args: list) -> None:
        if address == TEMPERATURE:
            t = _number(args)
            if not (0.0 <= t <= MAX_TEMPERATURE):
                self.counts.bad += 1
                return
            with self._lock:
                self._temperature = t
        elif address == TEMPO:
            r = _number(args)
            try:  # 0: the clock's reading again; else the rates Dancer.fixed_tempo takes
                rate = None if r == 0.0 else fixed_rate(r)
            except ValueError:
                self.counts.bad += 1
                return
            with self._lock:
                self._tempo = (True, rate)
        elif address == GENRE:
            try:
                if len(args) != 1 or not isinstance(args[0], str):
                    raise ValueError(args)
                code = genre_code(args[0])
            except ValueError:
                self.counts.bad += 1
                return
            with self._lock:
                self._genre = (True, code)
        elif address == RESET:
            if not args:
                seed = None
            elif len(args) == 1 and isinstance(args[0], int) and not isinstance(args[0], bool):
                seed = int(args[0]) if args[0] >= 0 else None
                if seed is None:
                    self.counts.bad += 1
                    return
            else:
                self.counts.bad += 1
                return
            with self._lock:
                self._reset = (True, seed)
        elif address == META:
            if args:
                self.counts.bad += 1
                return
            with self._lock:
                self._meta = True
        else:
            self.counts.unknown += 1
            return
        self.counts.applied += 1

    def apply(self, dancer) -> None:
        """Hand the pending changes to ``dancer`` (on the model thread, between frames)."""
        with self._lock:
            t, self._temperature = self._temperature, None
            (tempo, rate), self._tempo = self._tempo, (False, None)
            (genre, code), self._genre = self._genre, (False, None)
            (reset, seed), self._reset = self._reset, (False, None)
            meta, self._meta = self._meta, False
        if meta and self.on_meta is not None:
            self.on_meta()
        if t is not None:
            dancer.temperature = t
        if tempo:
            dancer.fixed_tempo = rate
        if genre:
            try:
                dancer.fixed_genre = code
            except ValueError:  # a genre this model has not: counted, never fatal
                self.counts.applied -= 1
                self.counts.bad += 1
        if reset:
            dancer.reset(seed)


def _number(args: list) -> float:
    """The one number a message carries (an OSC float or int), else NaN."""
    ok = len(args) == 1 and isinstance(args[0], (int, float)) and not isinstance(args[0], bool)
    return float(args[0]) if ok else math.nan


class ControlledDancer:
    """A ``Dancer`` that takes the pending controls before every step; otherwise the same."""

    def __init__(self, dancer, controls: Controls) -> None:
        self._dancer = dancer
        self._controls = controls

    def step(self, feature_frame):
        self._controls.apply(self._dancer)
        return self._dancer.step(feature_frame)

    def run(self, features):
        self._controls.apply(self._dancer)
        return self._dancer.run(features)

    def __getattr__(self, name: str):
        return getattr(self._dancer, name)

    def __setattr__(self, name: str, value) -> None:
        if name.startswith("_"):
            object.__setattr__(self, name, value)
        else:
            setattr(self._dancer, name, value)


class ControlServer:
    """The UDP listener on 127.0.0.1:``port`` feeding a ``Controls``; ``close`` stops it."""

    def __init__(self, port: int, controls: Controls | None = None) -> None:
        self.controls = controls or Controls()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(("127.0.0.1", int(port)))
        except (OSError, OverflowError) as err:
            self.sock.close()
            raise DeviceError(f"cannot listen for control messages on 127.0.0.1:{port}: "
                              f"{getattr(err, 'strerror', None) or err}") from None  # fmt: skip
        self.port = self.sock.getsockname()[1]
        self.sock.settimeout(0.1)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="livedance-control", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                dgram = self.sock.recv(65535)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            self.controls.handle(dgram)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.sock.close()


__all__ = [
    "RESET",
    "TEMPERATURE",
    "TEMPO",
    "ControlCounts",
    "ControlServer",
    "ControlledDancer",
    "Controls",
]
