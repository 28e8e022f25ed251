"""The session ``live`` and ``play`` share: a block source -> features -> one model step per music
frame -> the sinks (OSC, ...) and the window, with skipped frames, overflows and latency counted.

``live`` and ``play`` differ only in what they hand to ``run_session``: the block source (the
microphone's ``Capture``, or the song being played, ``Playback`` / ``SilentPlayback``) and the
pacing hook (``SkipLate``: a live frame goes out at once and a late one is skipped;
``HoldUntilHeard``: a played frame waits until its music reaches the loudspeaker). Setup and
teardown (socket checks, model load, sinks, renderer, signals, the status line, closing
everything on every way out) are written once, here.

Threads and queues:

- PortAudio's thread runs the source's callback: it copies each block into a bounded queue
  (about 4 s of audio for the microphone). Drop policy: a block that finds the queue full is
  dropped and counted (``dropped``); the worker sees the gap in sample positions and feeds
  silence of the same length, so frame ``k`` still belongs to audio time ``k / fps`` from the
  stream start.
- The worker thread drains that queue into the ``FeatureExtractor`` (the object that made the
  training features) and calls ``Dancer.step`` once per feature frame, in audio time. Each pose
  goes straight to the sinks (OSC: connected, non-blocking sockets, a send never waits, failures
  are counted) and to the renderer's pose slot (``Renderer.push``: the newest two poses are
  kept, older ones are overwritten, so the window never holds the worker up).
- Pacing: before each frame the pacing hook says whether to send it. ``SkipLate`` skips a frame
  whose audio arrived more than ``max_lag`` seconds ago while newer audio is already waiting
  (counted, ``skipped``): after a stall the worker jumps back to the present instead of running
  late forever. ``HoldUntilHeard`` sleeps until the stream clock reaches the frame's DAC time.
- The worker and PortAudio's callback thread ask for real-time (SCHED_FIFO) scheduling where the
  system allows it (``--no-realtime`` to keep normal priority): a busy machine then delays the
  poses less. Both threads sleep most of every 40 ms frame.
- A lost input device (``reconnect``): the worker keeps sending the last pose at the frame rate
  while a reconnect thread (``livedance-reconnect``, normal priority) tries ``reopen()`` once a
  second; the new stream is handed over when an attempt succeeds, and the held poses go on until
  the first fresh pose (a sound server's new stream takes a while to deliver current audio).
  Only that thread touches the stream meanwhile; ``Capture.close`` waits for an attempt in flight.
- The main thread draws the window at its own refresh rate (interpolating between the last two
  poses), prints the status line once a second and stops everything on Ctrl-C, window close,
  SIGTERM or the end of ``--duration``: stream closed, worker joined, sinks closed.

Latency of frame ``k``: the stream-clock time just after its OSC datagrams were sent minus the
ADC time of its last audio sample (input sample ``(k + 1) * rate / fps - 1``, timed from the
ADC time PortAudio gave for the block holding it). It includes the capture block size, the
resampler's delay, waiting in the queue, features, the model step and the OSC send. Latency
percentiles leave out the first ``warmup`` (2) seconds of audio: the audio server hands over its
start-up backlog there (PulseAudio: about 0.35 s of audio, delivered over the first second).
Memory is flat: queues are bounded and the percentiles come from fixed-size histograms.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from livedance.errors import DeviceError
from livedance.run.hooks import PoseChain, build_hooks, genre_names, set_genre
from livedance.run.stats import Histogram, LiveStats, rss_mb
from livedance.sinks.osc import DEFAULT_PORT, OscSender, OscTarget, open_socket

log = logging.getLogger("livedance")

NO_AUDIO_S = 5.0  # seconds without a block (the process running) before the device counts as gone
STALL_S = 1.0  # a worker loop turn this much longer than its wait: the process was not running
STALE_FACTOR = 4  # a live frame older than this many max_lag is skipped, newer audio or not
CLOCK_GAP_S = 0.25  # a block this much later on the stream clock than its position: a gap
GAP_PIECE = 4096  # samples of silence fed at a time for a gap (bounded memory)
MAX_WINDOW_PERIOD = 1 / 60  # the window loop never draws faster than 60 Hz
START_GRACE_S = 10.0  # extra time the first block may take (sound servers start slowly)
RECONNECT_S = 1.0  # a lost device: a reopen attempt once a second (on the reconnect thread)


# -- what a session is made of ----------------------------------------------------------------


class BlockSource(Protocol):
    """Where the audio comes from: ``livedance.audio.capture.Capture`` or a playback source.

    ``read`` returns ``livedance.audio.capture.Block`` objects (samples, ADC/DAC time of the first
    sample on the stream clock, arrival time, position) or None after ``timeout`` seconds.
    """

    samplerate: int
    device: object  # has .name
    kind: str  # "input" or "output", for messages
    overflows: int
    dropped: int

    def start(self) -> None: ...
    def read(self, timeout: float | None = None): ...
    def pending(self) -> int: ...
    def now(self) -> float: ...
    def close(self) -> None: ...


class Sink(Protocol):
    """Where poses go: ``livedance.sinks.osc.OscSender`` and any sender with the same methods."""

    errors: int

    def send_meta(self) -> None: ...
    def send_frame(self, k: int, audio_time: float, joints: np.ndarray, root, beat) -> None: ...
    def send_stats(self, values: dict[str, float]) -> None: ...
    def close(self) -> None: ...


class Pacing(Protocol):
    """Decides, just before frame ``k`` is stepped, whether it is sent (True) or skipped.

    Args:
        session: the running session (its ``source`` and ``stopping`` event).
        due: stream-clock time of the frame's last audio sample (ADC time live, DAC time played).
        arrival: stream-clock time that sample reached livedance.
        more_waiting: newer audio is already waiting (in this batch or the source's queue).
    """

    def __call__(
        self, session: Session, due: float, arrival: float, more_waiting: bool
    ) -> bool: ...


@dataclass(frozen=True)
class SkipLate:
    """Live pacing: send at once; skip a frame recorded over ``max_lag`` s ago while newer waits."""

    max_lag: float = 0.1

    def __call__(self, session: Session, due: float, arrival: float, more_waiting: bool) -> bool:
        # Judged by the capture clock (when the sample was recorded), not by when its block
        # reached the queue: after a stall the backlog arrives all at once, and all of it is old.
        lag = session.source.now() - due
        # Late while newer audio waits: skip to catch up. Long gone (a stall's backlog, still
        # trickling in): skip even when nothing newer waits yet.
        # The sound server's start-up backlog (the first ``warmup`` seconds) is not stale.
        stale = (
            lag > STALE_FACTOR * self.max_lag and session.handled >= session.warmup * session.fps
        )
        return not ((lag > self.max_lag and more_waiting) or stale)


@dataclass(frozen=True)
class HoldUntilHeard:
    """Playback pacing: hold each frame until its music is heard (the stream reaches ``due``)."""

    def __call__(self, session: Session, due: float, arrival: float, more_waiting: bool) -> bool:
        wait = due - session.source.now()
        return not (wait > 0 and session.stopping.wait(wait))


def _realtime_priority(priority: int = 10) -> bool:
    """Ask for real-time (SCHED_FIFO) scheduling of the calling thread; False if not allowed.

    The worker sleeps most of each 40 ms frame, so a real-time priority costs others little
    and keeps a busy machine from delaying poses. Needs CAP_SYS_NICE or an rtprio limit
    (``ulimit -r``); without it the worker runs at normal priority.
    """
    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # this thread only
    except (OSError, ValueError):
        return False
    return True


def _normal_priority() -> None:
    """Back to normal (SCHED_OTHER) scheduling for the calling thread, where it had more."""
    if hasattr(os, "sched_setscheduler"):
        with contextlib.suppress(OSError, ValueError):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


@dataclass
class _Anchor:
    pos: int  # first input sample of the block
    adc: float  # ADC (or DAC) time of that sample (stream clock)
    arrival: float  # when the callback delivered the block (stream clock)


# -- the worker -------------------------------------------------------------------------------


class Session:
    """The worker: blocks of a source -> features -> ``Dancer.step`` -> sinks and the renderer.

    Args:
        dancer: a ``livedance.model.dancer.Dancer``.
        source: an opened (not yet started) ``BlockSource``.
        sinks: senders for the dancer's skeleton (``OscSender`` ...).
        renderer: a ``livedance.render.Renderer`` to push poses to, or None.
        pacing: the ``Pacing`` hook (default ``SkipLate()``).
        duration: stop after this many seconds of audio (None: run until stopped).
        warmup: seconds of audio left out of the latency percentiles.
        stall: (audio time, seconds): hold the worker once, for tests and benchmarks.
        realtime: ask for real-time scheduling of the worker thread (see ``_realtime_priority``).
        reconnect: when the device goes away, hold the last pose and wait for a device of the
            same name (``_outage``); False: end the session with a ``DeviceError``.
    """

    def __init__(
        self,
        dancer,
        source: BlockSource,
        sinks: Sequence[Sink],
        renderer=None,
        *,
        pacing: Pacing | None = None,
        duration: float | None = None,
        warmup: float = 2.0,
        stall: tuple[float, float] | None = None,
        realtime: bool = True,
        reconnect: bool = False,
        hooks: Sequence[Callable] = (),
        gain: float = 1.0,
    ) -> None:
        from livedance.features import FeatureExtractor

        self.dancer = dancer
        self.source = source
        self.sinks = list(sinks)
        self.renderer = renderer
        self.pacing: Pacing = pacing or SkipLate()
        self.fps = float(dancer.fps)
        cfg = dancer.feature_config
        self.extractor = FeatureExtractor(cfg, input_rate=source.samplerate)
        self._beat_i = cfg.index("beat")
        self._bpm_i = cfg.index("bpm")
        self._hop_in = source.samplerate / self.fps  # input samples per pose frame
        self.duration = duration
        self.reconnect = reconnect
        self.warmup = float(warmup)
        self._stall = stall
        self._anchors: deque[_Anchor] = deque(maxlen=512)
        self._expected = 0  # next input sample position
        self.stopping = threading.Event()
        self._finished = threading.Event()
        self._thread: threading.Thread | None = None
        self._reconnector: threading.Thread | None = None  # reopens a lost device (_reconnect)
        self.error: BaseException | None = None
        self._want_realtime = realtime
        self.hooks = list(hooks)  # per-pose hooks (run.hooks): gate, grounding, smoothing, audio
        self._chain = PoseChain(dancer, self.hooks)
        self.gain = float(gain)  # input gain (linear), before the features
        self.realtime = False  # whether the worker got real-time scheduling
        self.done = False  # the duration was reached
        self.latency = Histogram()
        self.processing = Histogram()
        self.steps = Histogram()
        self.frames = 0
        self.skipped = 0
        self.beats = 0
        self.gap_samples = 0  # silence fed for audio the source lost (dropped blocks, clock gaps)
        self.gaps = 0  # times the stream clock jumped ahead of the samples (a suspended source)
        self.stalls = 0  # times the worker did not run for over STALL_S (SIGSTOP, a busy machine)
        self.stalled_s = 0.0  # seconds lost in those stalls
        self.late_sent = 0  # frames sent late (over the lag, nothing newer waiting): not in p99
        self.outages = 0  # times the device went away
        self.outage_s = 0.0  # seconds without a device
        self.held = 0  # frames sent with the last pose while the device was away
        self._held_until = -1  # frames up to this one went out as held poses
        self._last_pose = None
        self._offset = 0  # samples of silence inserted for clock gaps
        self._last_anchor: _Anchor | None = None
        self.last_frame = -1  # index of the last frame sent
        self.handled = 0  # frames handled (sent or skipped)
        self.drawn = 0  # window frames drawn by the main thread
        self.rss_start_mb = 0.0
        self.rss_end_mb = 0.0
        self.started_wall = 0.0
        self.stats = LiveStats()
        self._tick_frames = 0
        self._tick_wall = 0.0
        self._tick_step = 0.0
        self._tick_n = 0
        self._next_tick = 1.0

    # -- control ----------------------------------------------------------------------------

    def start(self) -> None:
        """Warm the model up, announce the skeleton to the sinks, start the worker and stream."""
        zero = np.zeros(self.dancer.feature_config.dim, np.float32)
        for _ in range(3):  # first calls allocate; keep that out of the first frames
            self.dancer.step(zero)
        self.dancer.reset()
        for sink in self.sinks:
            sink.send_meta()
        self._thread = threading.Thread(target=self._run, name="livedance-worker", daemon=True)
        self.started_wall = time.monotonic()
        self._tick_wall = self.started_wall
        self.rss_start_mb = rss_mb()
        self._thread.start()
        self.source.start()

    def wait(self, timeout: float | None = None) -> bool:
        """True once the worker has finished (duration reached, device gone or an error)."""
        return self._finished.wait(timeout)

    def stop(self) -> None:
        """Join the worker, then close the stream (idempotent). Final stats: fps over the run."""
        self.stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        if self._reconnector is not None and self._reconnector.is_alive():
            # A reopen in flight: close waits for it (Capture.close), and PortAudio's complaints
            # about the device still away stay off the terminal, as during the show.
            with native_stderr_silenced():
                self.source.close()
                self._reconnector.join(timeout=1)
        else:
            self.source.close()
        self.rss_end_mb = rss_mb()
        wall = time.monotonic()
        final = self._snapshot(wall)
        run = wall - self.started_wall if self.started_wall else 0.0
        self.stats = replace(final, fps=self.frames / run if run > 0 else 0.0)

    @property
    def send_errors(self) -> int:
        return sum(s.errors for s in self.sinks)

    # -- worker -----------------------------------------------------------------------------

    def _run(self) -> None:
        last_block = None
        self.realtime = self._want_realtime and _realtime_priority()
        wait = 0.2
        last_turn = time.monotonic()
        try:
            while not self.stopping.is_set():
                block = self.source.read(timeout=wait)
                now = time.monotonic()
                lost = now - last_turn - wait
                last_turn = now
                if lost > STALL_S:  # we were not running (SIGSTOP, a swapping machine)
                    self.stalls += 1
                    self.stalled_s += lost
                    if last_block is not None:
                        last_block = now  # a stall is not a lost device: wait for audio anew
                if block is None:
                    waited = now - (last_block or self.started_wall)
                    limit = NO_AUDIO_S + (0 if last_block else START_GRACE_S)
                    gone = last_block is not None and not getattr(self.source, "alive", True)
                    if waited > limit or gone:
                        lost = (f"no audio from {self.source.kind} device "
                                f"{self.source.device.name!r} for {waited:.0f} s"
                                if not gone else f"{self.source.kind} device "
                                f"{self.source.device.name!r} stopped")  # fmt: skip
                        if not (self.reconnect and hasattr(self.source, "reopen")):
                            raise DeviceError(f"{lost}; is it still connected?")
                        self._outage(lost)
                        if self.done:
                            break
                        last_block = last_turn = time.monotonic()
                    continue
                last_block = now
                self._block(block)
                if self.done:
                    break
        except BaseException as err:  # handed to the main thread, which re-raises it
            self.error = err
        finally:
            self._finished.set()

    def _outage(self, what: str) -> None:
        """The device is gone: say so once, keep the receivers fed with the last pose at the
        frame rate, and reopen a device of the same name (``_reconnect``, on a thread of its
        own: a slow reopen holds up no pose) until the show is back or the session stops.

        Back means a fresh pose went out, not just a stream reopened: a new stream of a sound
        server delivers nothing for a while, then a backlog that ``_frame`` skips as stale, and
        held poses go on meanwhile. Audio time goes on with the clock (the time away becomes a
        gap). Held poses take indices after the last frame; once the new stream has delivered,
        the newest index on its time line (a skipped frame's), or the last held index again while
        that time line is still behind it (as ``--osc-rate`` repeats an index): the fresh frames
        that follow carry higher indices, and the rate stays the frame rate throughout.
        """
        log.warning("%s: holding the last pose and waiting for it to come back", what)
        self.outages += 1
        lost_at = time.monotonic()
        period = 1.0 / self.fps
        self._held_until = max(self._held_until, self.last_frame)
        frames_before, handled_before = self.frames, self.handled
        back = self._reconnect()
        back_at = None  # when the reopened stream was handed over to this thread
        next_due = lost_at + period
        while not (self.stopping.is_set() or self.done):
            now = time.monotonic()
            if back_at is None and back.is_set():  # the reconnect thread is done with the source
                back_at = now
                log.warning("%s device %r is back", self.source.kind, self.source.device.name)
            if back_at is not None:
                block = self.source.read(timeout=max(0.0, next_due - now))
                if block is not None:
                    self._block(block)
                    if self.frames > frames_before:  # a fresh pose went out: the show is back
                        break
                elif not getattr(self.source, "alive", True) or (
                    self.handled == handled_before
                    and time.monotonic() - back_at > NO_AUDIO_S + START_GRACE_S
                ):  # the new stream died or never delivered: try again
                    back, back_at = self._reconnect(), None
            elif self.stopping.wait(max(0.0, next_due - now)):
                break
            now = time.monotonic()
            if now < next_due:
                continue
            next_due += period
            if next_due <= now:  # behind (a stall, a long batch): no burst, go on from now
                next_due = now + period
            if self.handled > handled_before:  # the new stream's time line: its newest frame,
                k = max(self.handled - 1, self._held_until)  # or the last held one, if behind
            else:
                k = self._held_until + 1
            if self._last_pose is not None:
                joints, root = self._last_pose
                for sink in self.sinks:
                    sink.send_frame(k, k / self.fps, joints, root, None)
                if self.renderer is not None:
                    self.renderer.push(joints, root)
                self.held += 1
            self._held_until = k
        self.outage_s += time.monotonic() - lost_at

    def _reconnect(self) -> threading.Event:
        """Start a thread that tries ``source.reopen()`` every ``RECONNECT_S`` until it works or
        the session stops; the event is set once the new stream is handed over. The worker must
        not use the source's stream until then (reading its queue is fine)."""
        back = threading.Event()

        def attempts() -> None:
            _normal_priority()  # a thread inherits the worker's real-time priority
            while not self.stopping.is_set():
                started = time.monotonic()
                try:
                    ok = self.source.reopen()
                except Exception:  # noqa: BLE001 - one failed attempt; the next one may work
                    ok = False
                if ok:
                    back.set()
                    return
                self.stopping.wait(max(0.0, RECONNECT_S - (time.monotonic() - started)))

        self._reconnector = threading.Thread(target=attempts, name="livedance-reconnect",
                                             daemon=True)  # fmt: skip
        self._reconnector.start()
        return back

    def _block(self, block) -> None:
        adc = block.adc_time or block.arrival or self.source.now()
        arrival = block.arrival or adc
        rate = self.source.samplerate
        last = self._last_anchor
        # A played song loses no audio (the source holds all of it); its DAC times jump while
        # the output buffer fills, which is no gap. Only a recorded input can lose audio.
        if last is not None and block.adc_time and self.source.kind == "input":
            # The stream clock says when this block was recorded; its position says how much
            # audio came before it. A source that was suspended (or lost audio without saying
            # so) shows as a block recorded later than its position implies: fill the gap with
            # silence, so audio time keeps up with the clock.
            late = adc - (last.adc + (block.pos + self._offset - last.pos) / rate)
            if late > CLOCK_GAP_S:
                self.gaps += 1
                self._offset += int(round(late * rate))
        pos = block.pos + self._offset  # position on the session's audio time line
        if pos > self._expected:  # audio was lost: keep audio time with silence
            gap = pos - self._expected
            self.gap_samples += gap
            gap_adc = adc - gap / rate
            # In pieces: a long gap (a suspended source, a device away) allocates nothing in
            # proportion to its length, which would stay with the allocator for good.
            silence = np.zeros((min(gap, GAP_PIECE), block.samples.shape[1]), np.float32)
            for at in range(0, gap, GAP_PIECE):
                anchor = _Anchor(self._expected + at, gap_adc + at / rate, arrival)
                self._feed(silence[: min(GAP_PIECE, gap - at)], anchor, more=at + GAP_PIECE < gap)
        anchor = _Anchor(pos, adc, arrival)
        self._last_anchor = anchor
        self._feed(block.samples, anchor)
        self._expected = pos + len(block.samples)

    def _feed(self, samples: np.ndarray, anchor: _Anchor, *, more: bool = False) -> None:
        """Features of ``samples`` and a frame for each; ``more``: samples of the same batch
        follow (the pieces of a gap), so its last frame is not the newest audio."""
        self._anchors.append(anchor)
        feats = self.extractor.push(samples * self.gain if self.gain != 1.0 else samples)
        first = self.extractor.frames - len(feats)
        for i, feat in enumerate(feats):
            if self.done or self.stopping.is_set():
                return
            self._frame(first + i, feat, more or i < len(feats) - 1)

    def _locate(self, sample: int) -> tuple[float, float]:
        """(ADC time, arrival time) of input sample ``sample``."""
        for a in reversed(self._anchors):
            if a.pos <= sample:
                return a.adc + (sample - a.pos) / self.source.samplerate, a.arrival
        a = self._anchors[0]  # older than every anchor kept: extrapolate
        return a.adc + (sample - a.pos) / self.source.samplerate, a.arrival

    def _frame(self, k: int, feat: np.ndarray, more_in_batch: bool) -> None:
        audio_time = k / self.fps
        beat = None
        if feat[self._beat_i] >= 0.5:
            beat = (self.beats, float(feat[self._bpm_i]) * 100.0)
            self.beats += 1
        if self._stall is not None and audio_time >= self._stall[0]:
            time.sleep(self._stall[1])
            self._stall = None
        last_sample = math.ceil((k + 1) * self._hop_in) - 1
        due, arrival = self._locate(last_sample)
        if k <= self._held_until:  # sent as a held pose while the device was away
            self.skipped += 1
            self.handled = k + 1
            return
        more_waiting = more_in_batch or self.source.pending() > 0
        if not self.pacing(self, due, arrival, more_waiting):
            if self.stopping.is_set():
                return
            self.skipped += 1
        else:
            # the model step, then run.hooks: gate, grounding, smoothing, /livedance/audio
            joints, root, step = self._chain(k, feat)
            self._last_pose = (joints, root)
            for sink in self.sinks:
                sink.send_frame(k, audio_time, joints, root, beat)
            sent = self.source.now()
            if self.renderer is not None:
                self.renderer.push(joints, root)
            self.frames += 1
            self.last_frame = k
            if step > 0.0:  # 0: the model rested (the gate at rest), not a step
                self.steps.add(step)
                self._tick_step += step
                self._tick_n += 1
            if sent - due > getattr(self.pacing, "max_lag", math.inf):
                self.late_sent += 1  # the tail of a stall: counted apart, not in the percentiles
            elif audio_time >= self.warmup:
                self.latency.add(sent - due)
                self.processing.add(sent - arrival)
        self.handled = k + 1
        end = (k + 1) / self.fps
        if end >= self._next_tick:
            self._next_tick = math.floor(end) + 1.0
            self.stats = self._snapshot(time.monotonic(), end)
            values = self.stats.osc_values()
            for sink in self.sinks:
                sink.send_stats(values)
        if self.duration is not None and end >= self.duration - 1e-9:
            self.done = True

    def _target_errors(self) -> tuple[tuple[str, int], ...]:
        """Send errors per target of every sink (a sink without targets: per sink)."""
        out: list[tuple[str, int]] = []
        for sink in self.sinks:
            by_target = getattr(sink, "errors_by_target", None)
            out += list(by_target().items()) if by_target else [(type(sink).__name__, sink.errors)]
        return tuple(out)

    def _snapshot(self, wall: float, audio_time: float | None = None) -> LiveStats:
        dt = wall - self._tick_wall
        fps = (self.frames - self._tick_frames) / dt if dt > 0 else self.stats.fps
        step_ms = self._tick_step / self._tick_n * 1e3 if self._tick_n else float("nan")
        self._tick_wall, self._tick_frames, self._tick_step, self._tick_n = (
            wall,
            self.frames,
            0.0,
            0,
        )
        return LiveStats(
            audio_time=self.handled / self.fps if audio_time is None else audio_time,
            frames=self.frames,
            skipped=self.skipped,
            overflows=self.source.overflows,
            dropped=self.source.dropped,
            send_errors=self.send_errors,
            beats=self.beats,
            fps=fps,
            step_ms=step_ms,
            step_p50_ms=self.steps.percentile(50) * 1e3,
            step_p99_ms=self.steps.percentile(99) * 1e3,
            latency_p50_ms=self.latency.percentile(50) * 1e3,
            latency_p99_ms=self.latency.percentile(99) * 1e3,
            latency_max_ms=self.latency.max * 1e3 if self.latency.count else float("nan"),
            processing_p50_ms=self.processing.percentile(50) * 1e3,
            processing_p99_ms=self.processing.percentile(99) * 1e3,
            rss_mb=rss_mb(),
            stalls=self.stalls,
            stalled_s=self.stalled_s,
            gaps=self.gaps,
            gap_s=self.gap_samples / self.source.samplerate,
            late_sent=self.late_sent,
            outages=self.outages,
            outage_s=self.outage_s,
            target_errors=self._target_errors(),
        )


# -- setup, the main loop and teardown: once for live and play --------------------------------


@dataclass
class SessionOptions:
    """What a ``live`` or ``play`` run was asked for, beyond its source and pacing."""

    targets: list[OscTarget] = field(default_factory=lambda: [OscTarget("127.0.0.1", DEFAULT_PORT)])
    broadcast: bool = False  # allow broadcast OSC targets
    headless: bool = False  # no window
    model: Path | None = None  # checkpoint; None = the shipped DEFAULT_MODEL
    duration: float | None = None  # seconds of audio; None = until Ctrl-C / window closed
    status: bool = True  # print the status line once a second
    realtime: bool = True  # real-time scheduling for the worker and the audio callback, if allowed
    stall: tuple[float, float] | None = None  # (audio time, seconds): a test stall
    warmup: float = 2.0  # seconds of audio left out of the latency percentiles
    title: str = "livedance"  # window title
    reconnect: bool = False  # hold the last pose and wait when the input device goes away
    vmc_targets: list[OscTarget] = field(default_factory=list)  # VMC receivers (sinks.vmc)
    vmc_bundle: bool = True  # VMC in bundles (False: one datagram per message)
    vmc_rate: float | None = None  # VMC output rate in Hz, interpolated; None = one per pose
    vmc_smoothing: bool = False  # One-Euro smoothing of the VMC bone rotations
    seed: int = 0  # seed of a sampling model's draws (the same seed, the same dance)
    temperature: float = 1.0  # sampling temperature (0: calm and deterministic)
    tempo_follow: bool = True  # the dance follows the music's tempo (a model with a tempo clock)
    tempo_rate: float | None = None  # a tempo rate set by hand (Dancer.fixed_tempo); None: read
    genre: str | None = None  # a genre code set by hand (Dancer.fixed_genre); None: heard
    control_port: int | None = None  # OSC control input on 127.0.0.1 (run.control); None: none
    gate_db: float | None = None  # rest in silence below this input level (run.gate); None: off
    gain_db: float = 0.0  # input gain before the features (quiet inputs)
    ground: bool = True  # the lowest foot on the floor (model.ground)
    smooth: bool = False  # One-Euro smoothing of the positions (run.hooks.Smoothing)
    osc_rate: float | None = None  # OSC frames per second, interpolated; None: one per pose
    window_size: tuple[int, int] = (1280, 720)  # the window's initial size
    camera: str = "follow"  # camera preset (render.scene.CAMERAS)
    trail: bool = True  # draw the root's trail on the floor
    floor: bool = True  # draw the floor grid
    background: object = None  # RGBA tuple, or None for the default colour
    fullscreen: bool = False  # open the window fullscreen
    monitor: int | None = None  # the monitor for fullscreen (index; None: the primary)


def open_sinks(opts: SessionOptions, dancer) -> list[Sink]:
    """The senders a session feeds, in the order they get each frame: OSC first, then VMC."""
    sinks: list[Sink] = [
        OscSender(
            opts.targets,
            dancer.skeleton,
            dancer.fps,
            broadcast=opts.broadcast,
            rate=opts.osc_rate,
            genres=genre_names(dancer),
        )
    ]
    if opts.vmc_targets:
        from livedance.avatar import OneEuroConfig, body_from_rig
        from livedance.sinks.vmc import VmcSender

        try:
            rig = getattr(dancer, "rig", None)  # the avatar's bones: the training data's lengths
            sinks.append(VmcSender(
                opts.vmc_targets, dancer.skeleton, dancer.fps,
                measures=body_from_rig(rig) if rig is not None else None,
                bundle=opts.vmc_bundle, rate=opts.vmc_rate,
                smoothing=OneEuroConfig() if opts.vmc_smoothing else None,
                broadcast=opts.broadcast,
            ))  # fmt: skip
        except BaseException:
            sinks[0].close()
            raise
    return sinks


@dataclass
class SessionResult:
    """How a session ended: the session (final counters), what stopped it, its source."""

    session: Session
    stopped_by: str  # "duration", "interrupt", "window" or "error"
    source: BlockSource
    model: Path
    error: BaseException | None = None  # what the worker raised (with raise_errors=False)


def run_session(
    opts: SessionOptions,
    open_source: Callable[[object], BlockSource],
    pacing: Pacing,
    *,
    precheck: Callable[[], None] | None = None,
    raise_errors: bool = True,
) -> SessionResult:
    """Check the cheap things, load the model, open the source, sinks and window, run, close.

    Args:
        opts: the shared options.
        open_source: the dancer -> an opened, not started ``BlockSource``.
        pacing: the session's pacing hook.
        precheck: called after the socket checks and before the model loads (device checks).
        raise_errors: raise what the worker raised after closing everything (default); False:
            hand it back in ``SessionResult.error`` with the final counters.

    Raises:
        DeviceError: bad OSC target, no such device, no display without headless, the device
            disappearing. CheckpointError: an unusable model. Whatever the worker raised.
    """
    from livedance.model import DEFAULT_MODEL
    from livedance.model.dancer import load_dancer

    for target in [*opts.targets, *opts.vmc_targets]:  # fail fast, before loading the model
        open_socket(target, broadcast=opts.broadcast).close()
    if precheck is not None:
        precheck()
    model_path = Path(opts.model or DEFAULT_MODEL)
    dancer = load_dancer(model_path)
    dancer.temperature = opts.temperature
    dancer.tempo_follow = opts.tempo_follow
    dancer.fixed_tempo = opts.tempo_rate
    set_genre(dancer, opts.genre, model_path)
    dancer.reset(opts.seed)  # Session.start's reset() keeps this seed
    source = renderer = session = control = None
    sinks: list[Sink] = []
    try:
        if opts.control_port is not None:
            from livedance.run.control import ControlledDancer, ControlServer

            control = ControlServer(opts.control_port)
            dancer = ControlledDancer(dancer, control.controls)
        sinks = open_sinks(opts, dancer)
        if control is not None:  # /livedance/control/meta: the meta again, between two frames
            control.controls.on_meta = lambda: [sink.send_meta() for sink in sinks]
        if not opts.headless:
            from livedance.render import Renderer

            renderer = Renderer(
                dancer.skeleton, opts.window_size, backend="window", title=opts.title,
                camera=opts.camera, trail=opts.trail, floor=opts.floor,
                background=opts.background, fullscreen=opts.fullscreen, monitor=opts.monitor,
            )  # fmt: skip
        source = open_source(dancer)
        # A played song ends by itself (its length); a microphone runs until stopped.
        duration = opts.duration if opts.duration is not None else getattr(source, "duration", None)
        session = Session(
            dancer, source, sinks, renderer, pacing=pacing, duration=duration,
            warmup=opts.warmup, stall=opts.stall, realtime=opts.realtime, reconnect=opts.reconnect,
            hooks=build_hooks(opts, dancer, sinks), gain=10.0 ** (opts.gain_db / 20.0),
        )  # fmt: skip
        with native_stderr_silenced():
            stopped_by = main_loop(session, renderer, opts.status)
    finally:
        if session is not None:
            session.stop()
        elif source is not None:
            source.close()
        for sink in sinks:
            sink.close()
        if renderer is not None:
            renderer.close()
        if control is not None:
            control.close()
            c = control.controls.counts
            if c.ignored:
                print(f"livedance: control: {c.ignored} of {c.received} messages ignored "
                      f"({c.bad} bad, {c.unknown} unknown)", file=sys.stderr)  # fmt: skip
    if session.error is not None and raise_errors:
        raise session.error
    return SessionResult(session, stopped_by, source, model_path, session.error)


@contextlib.contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """Send what C libraries write to file descriptor 2 (PortAudio's ``Expression ... failed``
    lines, ALSA's complaints when a device goes away) to /dev/null, while Python's own
    ``sys.stderr`` (the status line, warnings, errors) goes on to the terminal.

    Python's stream moves to a duplicate of the original descriptor; the livedance log handlers
    follow it. Everything is restored on the way out.
    """
    try:
        saved = os.dup(2)
        devnull = os.open(os.devnull, os.O_WRONLY)
    except OSError:  # no descriptor 2 (a detached process): nothing to silence
        yield
        return
    old_stream = sys.stderr
    new_stream = open(saved, "w", buffering=1, encoding=getattr(old_stream, "encoding", None),
                      errors="backslashreplace", closefd=False)  # fmt: skip
    handlers = [h for h in log.handlers if getattr(h, "stream", None) is old_stream]

    def point(fd: int, stream) -> None:  # descriptor 2 -> fd; Python's stderr -> stream
        sys.stderr.flush()
        os.dup2(fd, 2)
        sys.stderr = stream
        for h in handlers:
            h.setStream(stream)

    try:
        point(devnull, new_stream)
        yield
    finally:
        point(saved, old_stream)
        new_stream.close()
        os.close(saved)
        os.close(devnull)


def main_loop(session: Session, renderer, status: bool) -> str:
    """Start the session, draw the window and the status line until something stops it."""
    tty = sys.stderr.isatty()
    # Ctrl-C and SIGTERM only raise a flag that the loop reads: an exception raised from a
    # signal handler can land inside a glfw (ctypes) callback, where it is printed and lost.
    stop = threading.Event()
    previous: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None:
                previous[sig] = signal.signal(sig, lambda signum, frame: stop.set())
    shown = None
    try:
        session.start()
        next_status = time.monotonic() + 1.0
        while True:
            if stop.is_set():
                return "interrupt"
            if renderer is not None:
                t0 = time.monotonic()
                if not renderer.frame():
                    return "window"
                session.drawn += 1
                # vsync paces the loop; without it (e.g. a virtual display) cap it at 60 Hz
                finished = session.wait(max(0.0, MAX_WINDOW_PERIOD - (time.monotonic() - t0)))
            else:
                finished = session.wait(0.1)
            if finished:
                return "error" if session.error is not None else "duration"
            now = time.monotonic()
            if now >= next_status:
                next_status = now + 1.0
                stats = session.stats
                if renderer is not None:
                    renderer.set_status(f"{stats.frames} frames, {stats.skipped} skipped")
                if status and stats is not shown:
                    shown = stats
                    extra = "".join(f" | {h.status()}" for h in session.hooks
                                    if hasattr(h, "status"))  # fmt: skip
                    print(("\r" if tty else "") + stats.line() + extra, end="" if tty else "\n",
                          file=sys.stderr, flush=True)  # fmt: skip
    except KeyboardInterrupt:  # a handler other than ours (e.g. the loop run off the main thread)
        return "interrupt"
    finally:
        if status and tty:
            print(file=sys.stderr)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
