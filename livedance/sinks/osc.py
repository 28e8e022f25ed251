"""OSC output: every pose frame as OSC bundles (python-osc encoding) over UDP to each target.

Layout (documented for users in ``docs/osc.md``):

- ``/livedance/meta`` at start and again once a second (with the stats), so a receiver started
  late learns the joints: ``s`` skeleton, ``i`` joints, ``i`` dim, ``s`` units,
  ``i`` y_up, ``f`` fps, then one ``s`` per joint name; in the same bundle, where the model
  hears genres, ``/livedance/genres``: one ``s`` per genre, in the order of ``/livedance/dancer``'s
  index. The only messages with strings.
- Per pose frame, one bundle (split into several datagrams of at most 1472 bytes when needed;
  the first one always carries ``/livedance/frame``):
  ``/livedance/frame`` ``i`` frame index, ``f`` audio time (s);
  ``/livedance/audio`` ``f f f f f`` level (dBFS), onset strength, beat phase (0..1), tempo
  (bpm, tracked: ``livedance.run.tempo``), tempo confidence, when the session provides them;
  ``/livedance/dancer`` ``f i f`` what the dancer follows (``DANCER_FIELDS``), where the session
  sets it (a model's dancer: ``run.hooks.DancerOut``);
  ``/livedance/beat`` ``i`` beat index, ``f`` bpm (the tracked tempo), only on beat frames;
  ``/livedance/pose`` all joints as one flat ``f`` list (J x D, joint order of the meta message);
  ``/livedance/root`` ``f f f`` root position (m), only for skeletons with a root trajectory;
  ``/livedance/joint/<name>`` ``f f [f]`` one message per joint.
- ``/livedance/stats`` once a second (see ``STATS_FIELDS``); only finite numbers: a float
  not measured yet (latency in the first seconds) is sent as ``NOT_MEASURED`` (-1).

With ``rate`` (``--osc-rate HZ``, e.g. 60) a thread sends frames at that rate instead, each the
pose between the previous model frame and the newest, ``elapsed * fps`` of the way since the
newest arrived (so the stream trails the model by one frame, 40 ms): ``/livedance/frame`` then
carries the index of the newest pose and the interpolated audio time, ``/livedance/beat`` goes
out once, on the first tick after its frame.

Floats are float32, ints int32, bundles are stamped "immediately". Sockets are non-blocking
and connected once: a send that fails (no receiver, no route, buffer full) is counted in
``OscSender.errors`` and never raised into the caller's loop.
"""

from __future__ import annotations

import errno
import math
import socket
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.parsing import osc_types

from livedance.errors import DeviceError
from livedance.skeleton import Skeleton

MAX_RATE = 240.0  # Hz: the highest --osc-rate
MAX_DATAGRAM = 1472  # bytes: a 1500-byte Ethernet MTU minus the IPv4 (20) and UDP (8) headers
DEFAULT_PORT = 9000
PREFIX = "/livedance"
_BUNDLE_START = osc_types.write_string("#bundle") + osc_types.write_date(osc_types.IMMEDIATELY)
_BUNDLE_HEADER = len(_BUNDLE_START)  # 16: "#bundle\0" + 8-byte time tag
_SIZE = struct.Struct(">i")
NOT_MEASURED = -1.0  # a /livedance/stats float without a value yet (NaN is never sent)
AUDIO_FIELDS = ("level_db", "onset_strength", "beat_phase", "bpm", "tempo_confidence")
# /livedance/dancer: the rate the tempo clock steps the model at (1: the training tempo), the
# genre its steady reading names (an index into /livedance/genres; -1: none yet, or a model
# without one) and that genre's weight in the reading (0..1).
DANCER_FIELDS: tuple[tuple[str, str], ...] = (
    ("tempo_rate", "f"),
    ("genre", "i"),
    ("genre_weight", "f"),
)
_DANCER_TYPES = "".join(t for _, t in DANCER_FIELDS)
# /livedance/stats arguments, in order, with their OSC type.
STATS_FIELDS: tuple[tuple[str, str], ...] = (
    ("frames", "i"),  # pose frames sent so far
    ("skipped", "i"),  # frames skipped to catch up
    ("overflows", "i"),  # input overflows reported by the audio driver
    ("dropped", "i"),  # capture blocks dropped because the capture queue was full
    ("send_errors", "i"),  # OSC datagrams that could not be sent
    ("fps", "f"),  # pose frames sent per second, over the last second
    ("step_ms", "f"),  # mean model step time over the last second (ms)
    ("latency_p50_ms", "f"),  # ADC time of a frame's last sample -> OSC send, median (ms)
    ("latency_p99_ms", "f"),  # same, 99th percentile (ms)
    ("stalls", "i"),  # times the process did not run for over a second (frames caught up)
    ("gaps", "i"),  # times the input's clock ran ahead of its samples (silence filled in)
)
# ... then one int per OSC target, in --osc order: its send errors.


@dataclass(frozen=True)
class OscTarget:
    """One receiver: a host name or address and a UDP port."""

    host: str
    port: int

    def __str__(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"


def parse_target(text: str) -> OscTarget:
    """Parse ``HOST:PORT`` (``[v6addr]:PORT`` for IPv6; an empty host means 127.0.0.1).

    Raises:
        DeviceError: no port, a port that is not a number in 1..65535.
    """
    raw = text.strip()
    if raw.startswith("["):
        host, sep, port_text = raw[1:].partition("]:")
    else:
        host, sep, port_text = raw.rpartition(":")
    if not sep:
        raise DeviceError(f"OSC target {text!r} must be HOST:PORT, for example 127.0.0.1:9000")
    try:
        port = int(port_text)
    except ValueError:
        raise DeviceError(
            f"OSC target {text!r} has port {port_text!r}, which is not a number in 1..65535"
        ) from None
    if not 1 <= port <= 65535:
        raise DeviceError(f"OSC target {text!r} has port {port}, outside the range 1..65535")
    return OscTarget(host or "127.0.0.1", port)


def _message(address: str, types: str, values: Sequence) -> bytes:
    """One OSC message (python-osc builder) as bytes."""
    builder = OscMessageBuilder(address)
    for t, v in zip(types, values):
        builder.add_arg(v, t)
    return builder.build().dgram


class _FloatMessage:
    """A message of ``n`` float32 arguments at a fixed address: the address and type tag are
    encoded once (python-osc), only the arguments are packed per frame."""

    def __init__(self, address: str, n: int) -> None:
        self.head = osc_types.write_string(address) + osc_types.write_string("," + "f" * n)
        self.body = struct.Struct(f">{n}f")

    def encode(self, values: Sequence[float]) -> bytes:
        return self.head + self.body.pack(*values)


def pack_bundles(messages: Sequence[bytes], limit: int = MAX_DATAGRAM) -> list[bytes]:
    """Pack encoded messages, in order, into as few bundles of at most ``limit`` bytes as possible.

    Raises:
        ValueError: a single message that cannot fit in a bundle of ``limit`` bytes.
    """
    out: list[bytes] = []
    parts: list[bytes] = []
    size = 0
    for msg in messages:
        need = 4 + len(msg)
        if _BUNDLE_HEADER + need > limit:
            raise ValueError(f"an OSC message of {len(msg)} bytes exceeds {limit} bytes")
        if parts and size + need > limit:
            out.append(b"".join(parts))
            parts = []
        if not parts:
            parts.append(_BUNDLE_START)
            size = _BUNDLE_HEADER
        parts.append(_SIZE.pack(len(msg)))
        parts.append(msg)
        size += need
    if parts:
        out.append(b"".join(parts))
    return out


class FrameEncoder:
    """Turns pose frames of one skeleton into OSC datagrams (pure: no sockets)."""

    def __init__(
        self,
        skeleton: Skeleton,
        fps: float,
        *,
        limit: int = MAX_DATAGRAM,
        genres: Sequence[str] = (),
    ) -> None:
        self.skeleton = skeleton
        self.fps = float(fps)
        self.limit = limit
        self.genres = tuple(str(g) for g in genres)  # /livedance/genres, with the meta
        n, d = skeleton.n_joints, skeleton.dim
        self._pose = _FloatMessage(f"{PREFIX}/pose", n * d)
        self._root = _FloatMessage(f"{PREFIX}/root", 3)
        self._audio = _FloatMessage(f"{PREFIX}/audio", len(AUDIO_FIELDS))
        self._joints = [_FloatMessage(f"{PREFIX}/joint/{name}", d) for name in skeleton.joint_names]

    def meta(self) -> bytes:
        """The ``/livedance/meta`` bundle (one datagram)."""
        sk = self.skeleton
        types = "siisif" + "s" * sk.n_joints
        values = [sk.name, sk.n_joints, sk.dim, sk.units, int(sk.y_up), self.fps]
        msgs = [_message(f"{PREFIX}/meta", types, values + list(sk.joint_names))]
        if self.genres:
            msgs.append(_message(f"{PREFIX}/genres", "s" * len(self.genres), self.genres))
        return pack_bundles(msgs, self.limit)[0]

    def frame(
        self,
        index: int,
        audio_time: float,
        joints: np.ndarray,
        root: np.ndarray | None = None,
        beat: tuple[int, float] | None = None,
        audio: Sequence[float] | None = None,
        dancer: Sequence[float] | None = None,
    ) -> list[bytes]:
        """Datagrams of one pose frame.

        Args:
            index: pose frame index since the stream start.
            audio_time: audio time of the frame, seconds since the stream start (index / fps).
            joints: (J, D) joint coordinates in skeleton units.
            root: (3,) root position in metres, or None.
            beat: (beat index, bpm) when a beat was detected on this frame.
            audio: the ``AUDIO_FIELDS`` of this frame, or None.
            dancer: the ``DANCER_FIELDS`` of this frame, or None.
        """
        sk = self.skeleton
        joints = np.asarray(joints, dtype=np.float32)
        if joints.shape != (sk.n_joints, sk.dim):
            raise ValueError(
                f"pose of shape {joints.shape} does not fit skeleton {sk.name} "
                f"({sk.n_joints} x {sk.dim})"
            )
        msgs = [_message(f"{PREFIX}/frame", "if", (int(index), float(audio_time)))]
        if audio is not None:
            msgs.append(self._audio.encode([float(v) for v in audio]))
        if dancer is not None:
            rate, genre, weight = dancer
            values = (_finite(rate, 1.0), int(genre), _finite(weight, 0.0))
            msgs.append(_message(f"{PREFIX}/dancer", _DANCER_TYPES, values))
        if beat is not None:
            msgs.append(_message(f"{PREFIX}/beat", "if", (int(beat[0]), float(beat[1]))))
        rows = joints.tolist()
        msgs.append(self._pose.encode(joints.reshape(-1).tolist()))
        if root is not None:
            msgs.append(self._root.encode(np.asarray(root, np.float32).reshape(3).tolist()))
        msgs.extend(m.encode(row) for m, row in zip(self._joints, rows))
        return pack_bundles(msgs, self.limit)

    def stats(self, values: dict[str, float], target_errors: Sequence[int] = ()) -> bytes:
        """The ``/livedance/stats`` bundle: every name of ``STATS_FIELDS`` from ``values``, then
        the send errors of each target."""
        types = "".join(t for _, t in STATS_FIELDS) + "i" * len(target_errors)
        args = [int(values[n]) if t == "i" else _finite(values[n]) for n, t in STATS_FIELDS]
        args += [int(n) for n in target_errors]
        return pack_bundles([_message(f"{PREFIX}/stats", types, args)], self.limit)[0]


def _finite(value: float, fallback: float = NOT_MEASURED) -> float:
    """``value``, or ``fallback`` where it is not finite (NaN and infinities are never sent)."""
    value = float(value)
    return value if math.isfinite(value) else fallback


def open_socket(target: OscTarget, *, broadcast: bool = False) -> socket.socket:
    """Resolve ``target`` once and return a connected, non-blocking UDP socket.

    Raises:
        DeviceError: the host does not resolve, there is no route to it, or it is a broadcast
            address and ``broadcast`` is False.
    """
    try:
        infos = socket.getaddrinfo(target.host, target.port, type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as err:
        reason = getattr(err, "strerror", None) or str(err)
        raise DeviceError(
            f"OSC target {target}: cannot resolve host {target.host!r} ({reason})"
        ) from None
    # A name with both kinds of address is reached over IPv4, where most OSC receivers listen.
    infos.sort(key=lambda info: info[0] != socket.AF_INET)
    last: OSError | None = None
    for family, kind, proto, _, address in infos:
        sock = socket.socket(family, kind, proto)
        if broadcast:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        try:
            sock.connect(address)
        except OSError as err:
            sock.close()
            last = err
            continue
        sock.setblocking(False)
        return sock
    if last is not None and last.errno == errno.EACCES and not broadcast:
        raise DeviceError(
            f"OSC target {target} is a broadcast address: pass --broadcast to allow it"
        )
    reason = last.strerror if last is not None else "no usable address"
    raise DeviceError(f"OSC target {target} is unreachable ({reason})")


class UdpSinkBase:
    """What the UDP senders share: closing (the rate thread, then the sockets) and ``with``.

    Subclasses set ``_socks`` and, when they pace frames on a thread, ``_thread`` and ``_stop``.
    """

    _socks: list[socket.socket]

    def close(self) -> None:
        if getattr(self, "_thread", None) is not None:
            self._stop.set()
            self._thread.join()  # type: ignore[union-attr]
            self._thread = None
        for sock in self._socks:
            sock.close()
        self._socks.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class OscSender(UdpSinkBase):
    """Sends pose frames to every target; never raises on a failed send (counts it)."""

    def __init__(
        self,
        targets: Sequence[OscTarget],
        skeleton: Skeleton,
        fps: float,
        *,
        broadcast: bool = False,
        rate: float | None = None,
        genres: Sequence[str] = (),
    ) -> None:
        if rate is not None and not (0 < rate <= MAX_RATE):
            raise DeviceError(f"OSC rate {rate:g} Hz must be above 0 and at most {MAX_RATE:g}")
        self.targets = list(targets)
        self.encoder = FrameEncoder(skeleton, fps, genres=genres)
        self.fps = float(fps)
        self.rate = rate
        self.datagrams = 0  # datagrams handed to the network
        self.errors = 0  # datagrams that failed (no receiver, no route, buffer full)
        self.target_errors = [0] * len(self.targets)  # the same, per target (--osc order)
        self.last_error = ""
        # The frame's music analysis (AUDIO_FIELDS), set by the session's AudioOut hook before
        # each send_frame: sent as /livedance/audio, its tempo replaces the beat's raw bpm.
        self.audio: Sequence[float] | None = None
        # What the dancer follows (DANCER_FIELDS), set by the DancerOut hook: /livedance/dancer.
        self.dancer: Sequence[float] | None = None
        self._socks: list[socket.socket] = []
        self._thread: threading.Thread | None = None
        try:
            for target in self.targets:
                self._socks.append(open_socket(target, broadcast=broadcast))
        except DeviceError:
            self.close()
            raise
        self._lock = threading.Lock()
        self._frames: list[tuple[float, tuple]] = []  # (arrival, frame) of the last two
        self._beat: tuple[int, float] | None = None  # a beat still to be sent
        self._stop = threading.Event()
        if rate is not None:
            self._thread = threading.Thread(target=self._resample, name="osc-rate", daemon=True)
            self._thread.start()

    def _send(self, datagrams: Sequence[bytes]) -> None:
        for i, sock in enumerate(self._socks):
            for data in datagrams:
                try:
                    sock.send(data)
                    self.datagrams += 1
                except OSError as err:  # ECONNREFUSED, ENETUNREACH, EAGAIN (buffer full), ...
                    self.errors += 1
                    self.target_errors[i] += 1
                    self.last_error = err.strerror or type(err).__name__

    def errors_by_target(self) -> dict[str, int]:
        """Failed datagrams per target, ``"host:port" -> count``, in --osc order."""
        return {str(t): n for t, n in zip(self.targets, self.target_errors)}

    def send_meta(self) -> None:
        self._send([self.encoder.meta()])

    def send_frame(
        self,
        index: int,
        audio_time: float,
        joints: np.ndarray,
        root: np.ndarray | None = None,
        beat: tuple[int, float] | None = None,
    ) -> None:
        audio, dancer = self.audio, self.dancer
        if beat is not None and audio is not None and audio[3] > 0:
            beat = (beat[0], float(audio[3]))  # the tracked tempo, stable within a song
        if self._thread is None:
            self._send(self.encoder.frame(index, audio_time, joints, root, beat, audio, dancer))
            return
        frame = (int(index), float(audio_time), np.array(joints, np.float32),
                 None if root is None else np.array(root, np.float32), audio, dancer)  # fmt: skip
        with self._lock:
            self._frames = (self._frames + [(time.monotonic(), frame)])[-2:]
            if beat is not None:
                self._beat = beat

    def _resample(self) -> None:
        """The ``rate`` thread: each tick, the pose between the previous frame and the newest."""
        period = 1.0 / float(self.rate)  # type: ignore[arg-type]
        tick = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                frames = list(self._frames)
                beat, self._beat = self._beat, None
            if frames:
                arrival, (k, t, joints, root, audio, dancer) = frames[-1]
                if len(frames) == 2:
                    _, (_, t0, j0, r0, _, _) = frames[0]
                    a = min(max((time.monotonic() - arrival) * self.fps, 0.0), 1.0)
                    t = t0 + a * (t - t0)
                    joints = j0 + a * (joints - j0)
                    if root is not None and r0 is not None:
                        root = r0 + a * (root - r0)
                self._send(self.encoder.frame(k, t, joints, root, beat, audio, dancer))
            tick += period
            now = time.monotonic()
            if tick < now - period:  # fell behind (a stall): no burst to catch up
                tick = now
            self._stop.wait(max(tick - now, 0.0))

    def send_stats(self, values: dict[str, float]) -> None:
        """The stats, and the meta again: a receiver started late learns the joints."""
        self._send([self.encoder.stats(values, self.target_errors), self.encoder.meta()])
