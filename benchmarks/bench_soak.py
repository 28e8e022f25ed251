"""The one-hour soak: live on the virtual microphone with the window, two OSC targets (one
absent), and faults injected on a schedule.

    SOAK_WATCHDOG_S=4200 .venv/bin/python benchmarks/bench_soak.py [--minutes 60] [--model PATH]
        [--raw FILE.npz]

A private PulseAudio server plays the shared songs, chained into one stream, into a null sink;
``livedance live`` records its monitor, draws the window on a private Xvfb display and sends
OSC to a receiver in this process and to a port nobody listens on. At 1/6, 2/6, 3/6 and 4/6 of
the run (10, 20, 30, 40 minutes of an hour) it injects: a 2-s SIGSTOP, an 8-s SIGSTOP, a 3-s
suspend of the sink, the sink unloaded and loaded again 3 s later.

Every timing is on ONE clock, this process's monotonic clock: the arrival of every frame (the
kernel's receive stamp, carried onto that clock: a receiver thread scheduled late does not move
it) and the start and end of every fault (the audio time of a frame is its index, not a clock).
For each ``/livedance/frame`` the receiver notes its arrival A and its audio time k / fps, so
``offset = A - k / fps`` is the frame's latency plus a constant, plus a steady drift: the audio
time counts the samples the sound server delivered at their nominal rate, and its sample clock
runs at its own rate against the monotonic clock (the null sink: about +406 ppm, 0.24 s per 10
minutes). The drift is measured (the slope of each clean minute's smallest offset, between
faults) and removed, and the residual drift is reported; the constant changes only where a
fault moves the time line (audio lost or silence filled in). Measures:

- lateness p50 / p99 per 10 minutes: ``offset`` minus the floor of its clean minute (how much
  later than the minute's most punctual frame each frame arrived; the absolute floor, ADC to
  send, is about the live summary's latency p50, a few ms). Fault windows are left out.
- after each fault, back on time: seconds from the audio returning (SIGCONT sent, the sink
  resumed, the first audio that a new recorder, ``parec``, gets from the sink loaded again:
  about 2 s after the reload, for any client) to the first frame from which one second of
  frames arrives complete (>= 24 frames, consecutive indices) and each within 0.1 s of the
  offset that the show keeps after the fault (the median over 5..35 s after). The shift of that
  offset against the one before the fault is reported too: the audio time the fault cost.
- the OSC rate of every minute (counted from the first frame), skipped frames outside the fault
  windows (index jumps seen by the receiver; a window runs from 0.5 s before the fault to 3 s
  after the audio returned, or 1 s after the show was back if later), RSS every 10 s in MB
  (VmRSS; RssAnon, the heap, beside it: growth after the first minute, the part of it in the
  10-s steps around a fault, and over the second half), and the live process's own counters
  and its ADC-to-send latency (``--summary``, ``/livedance/stats``).

Targets (issue 14): 0 overflows, 0 skipped outside the faults, RSS growth < 5 MB,
25 +/- 0.25 frames per second in every minute (fault minutes marked), back within 1 s.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from array import array
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from helpers import UdpCollector, Xvfb, free_udp_port  # noqa: E402
from pulse import VirtualMic, missing_tools, write_playlist  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
FPS = 25.0
FRAME_MSG = b"/livedance/frame\x00\x00\x00\x00,if\x00"  # address (padded) and type tags
STATS_MSG = b"/livedance/stats"
ON_TIME_S = 0.1  # a frame within this of the show's offset after a fault is on time
FAULT_BEFORE_S, FAULT_AFTER_S = 0.5, 3.0  # a fault's window: start - 0.5 s .. audio back + 3 s


class FrameLog:
    """Keeps (arrival, frame index) of every ``/livedance/frame`` compactly (an hour of whole
    datagrams would be 130 MB), and every ``/livedance/stats`` datagram (one a second)."""

    def __init__(self) -> None:
        self.arrival = array("d")
        self.index = array("q")
        self.stats: list[tuple[float, bytes]] = []

    def __call__(self, data: bytes, now: float) -> bool:  # UdpCollector's keep: note, keep none
        at = data.find(FRAME_MSG, 0, 64)
        if at >= 0:
            k, _ = struct.unpack_from(">if", data, at + len(FRAME_MSG))
            self.arrival.append(now)
            self.index.append(k)
        elif STATS_MSG in data:
            self.stats.append((now, data))
        return False


def stats_values(data: bytes) -> list:
    from pythonosc.osc_packet import OscPacket

    for m in OscPacket(data).messages:
        if m.message.address == "/livedance/stats":
            return list(m.message.params)
    return []


def rss_mb(pid: int) -> tuple[float, float]:
    """(VmRSS, RssAnon) of ``pid`` in MB: the resident size, and of it the anonymous memory
    (the heap: what a leak grows; the rest is mapped files, which first use pages in)."""
    got = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key = line.split(":")[0]
            if key in ("VmRSS", "RssAnon"):
                got[key] = int(line.split()[1]) * 1024 / 1e6  # kB (KiB) -> MB, as live's
    return got.get("VmRSS", float("nan")), got.get("RssAnon", float("nan"))


def pactl(mic: VirtualMic, *args: str) -> str:
    return subprocess.run(["pactl", *args], env=mic.env, capture_output=True, text=True,
                          timeout=10).stdout  # fmt: skip


def inject(name: str, proc: subprocess.Popen, mic: VirtualMic, songs, tmp: Path, left: float):
    """Run one fault; returns the monotonic times it started and the audio was back."""
    if name == "unload":  # the music that goes on after the sink is back, written beforehand
        write_playlist(songs, tmp / "rest.wav", left + 60)
    start = time.monotonic()
    if name.startswith("stop"):
        proc.send_signal(signal.SIGSTOP)
        time.sleep(float(name[4:]))
        proc.send_signal(signal.SIGCONT)
    elif name == "suspend":
        pactl(mic, "suspend-sink", "virt", "1")
        time.sleep(3)
        pactl(mic, "suspend-sink", "virt", "0")
    else:  # unload: the device disappears, comes back 3 s later, and the music goes on
        mods = pactl(mic, "list", "short", "modules")
        mod = next(ln.split()[0] for ln in mods.splitlines() if "module-null-sink" in ln)
        pactl(mic, "unload-module", mod)
        time.sleep(3)
        pactl(mic, "load-module", "module-null-sink", "sink_name=virt")
        pactl(mic, "set-default-source", "virt.monitor")
        mic.play([tmp / "rest.wav"])
        # The audio is back when the new sink gives a recorder its first audio (a fresh null
        # sink delivers nothing to anyone for about 2 s: VirtualMic.first_audio).
        back = mic.first_audio()
        if back is not None:
            return start, back
    return start, time.monotonic()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the run (60)")
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped model)")
    ap.add_argument("--raw", type=Path, default=None,
                    help="also save the raw series (arrivals, indices, RSS, faults) as .npz")  # fmt: skip
    args = ap.parse_args()
    if missing_tools():
        sys.exit(f"PulseAudio tools missing: {', '.join(missing_tools())}")
    seconds = args.minutes * 60
    songs = sorted(DATA.glob("DANCE_*/audio.mp3"))
    load_start = os.getloadavg()
    log = FrameLog()
    rx = UdpCollector(keep=log)
    faults: list[tuple[str, float, float]] = []  # (name, start, audio back), monotonic
    rss: list[tuple[float, float, float]] = []  # (monotonic, VmRSS, RssAnon), MB
    with tempfile.TemporaryDirectory() as tmp, VirtualMic() as mic, Xvfb() as display:
        tmp = Path(tmp)
        playlist = write_playlist(songs, tmp / "soak.wav", seconds + 60)
        mic.play([playlist])
        time.sleep(0.5)
        env = dict(mic.env, DISPLAY=display)
        summary = tmp / "summary.json"
        cmd = [sys.executable, "-m", "livedance", "live", "--input", "pulse", "--quiet",
               "--duration", str(seconds), "--osc", f"127.0.0.1:{rx.port}",
               "--osc", f"127.0.0.1:{free_udp_port()}", "--summary", str(summary)]  # fmt: skip
        if args.model:
            cmd += ["--model", args.model]
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)  # fmt: skip
        t0 = time.monotonic()
        schedule = [(seconds * i / 6, name) for i, name in
                    enumerate(("stop2", "stop8", "suspend", "unload"), start=1)]  # fmt: skip
        next_rss = 0.0
        try:
            while proc.poll() is None:
                now = time.monotonic() - t0
                if schedule and now >= schedule[0][0]:
                    _, name = schedule.pop(0)
                    start, back = inject(name, proc, mic, songs, tmp, seconds - now)
                    faults.append((name, start, back))
                    print(f"soak: {name} at {start - t0:.1f} s, audio back at {back - t0:.1f} s",
                          file=sys.stderr, flush=True)  # fmt: skip
                if now >= next_rss:
                    next_rss += 10.0
                    rss.append((time.monotonic(), *rss_mb(proc.pid)))
                time.sleep(0.2)
            out, err = proc.communicate()
        finally:
            if proc.poll() is None:
                proc.kill()
            rx.close()
        if proc.returncode != 0:
            sys.exit(f"livedance live ended with {proc.returncode}:\n{err[-3000:]}")
        s = json.loads(summary.read_text())
    arrival = np.frombuffer(log.arrival, np.float64).copy()
    index = np.frombuffer(log.index, np.int64).copy()
    if args.raw:
        np.savez(args.raw, arrival=arrival - t0, index=index,
                 rss=np.array(rss) - [t0, 0, 0], faults_t=np.array([(a - t0, b - t0) for _, a, b in faults]),
                 faults_name=np.array([n for n, _, _ in faults]),
                 summary=json.dumps(s))  # fmt: skip
    stats = [(t - t0, stats_values(d)) for t, d in log.stats]
    report(
        args,
        s,
        arrival - t0,
        index,
        [(n, a - t0, b - t0) for n, a, b in faults],
        [(t - t0, *m) for t, *m in rss],
        stats,
        load_start,
        os.getloadavg(),
    )


def recovery(arrival, index, offset, fault, windows) -> tuple[float, float, float]:
    """(seconds from the audio's return to the show back on time, the shift of the offset it
    keeps, seconds from the fault's start to the first frame after it) for one fault."""
    _, start, back = fault

    def in_fault(t: np.ndarray) -> np.ndarray:
        return np.any([(t >= a) & (t <= b) for a, b in windows], axis=0)

    gap = arrival[arrival >= start]
    silent = (gap[0] - start) if len(gap) else float("nan")
    before = (arrival > start - 30.5) & (arrival < start - FAULT_BEFORE_S) & ~in_fault(arrival)
    later = (arrival > back + 5) & (arrival < back + 35)
    for a, _ in windows:  # leave out the next fault
        if a > back:
            later &= arrival < a
    if not later.any():
        return float("nan"), float("nan"), silent
    ref = np.median(offset[later])  # the offset the show keeps after the fault
    shift = ref - np.median(offset[before]) if before.any() else float("nan")
    on_time = np.abs(offset - ref) < ON_TIME_S
    for i in np.flatnonzero(arrival >= back):
        j = np.searchsorted(arrival, arrival[i] + 1.0)
        run = slice(i, j)
        if j - i >= 24 and on_time[run].all() and (np.diff(index[run]) == 1).all():
            return float(arrival[i] - back), shift, silent
    return float("nan"), shift, silent


def minute_floors(arrival, offset, clean, t_first, minutes) -> list[tuple[int, float]]:
    """(minute, the smallest offset in it) of every minute with over 100 clean frames."""
    out = []
    for m in range(minutes + 1):
        sel = (arrival >= t_first + m * 60) & (arrival < t_first + (m + 1) * 60) & clean
        if sel.sum() > 100:
            out.append((m, float(offset[sel].min())))
    return out


def segment_slopes(floors, faults, t_first) -> list[float]:
    """The slope (s per s) of the minute floors in each stretch between two faults."""
    edges = [0.0] + [b for _, _, b in faults] + [np.inf]
    slopes = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        pts = [(m * 60, f) for m, f in floors
               if m >= 1 and lo < t_first + m * 60 and t_first + (m + 1) * 60 < hi]  # fmt: skip
        if len(pts) >= 3:
            tt, ff = np.array(pts).T
            slopes.append(float(np.polyfit(tt, ff, 1)[0]))
    return slopes


def report(args, s, arrival, index, faults, rss, stats, load_start, load_end) -> None:
    """The table. Times are seconds on the monotonic clock from the start of ``live``."""
    offset = arrival - index / FPS  # latency + a constant that only a fault moves, + drift
    windows = [(a - FAULT_BEFORE_S, b + FAULT_AFTER_S) for _, a, b in faults]

    def in_fault(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        return np.any([(t >= a) & (t <= b) for a, b in windows], axis=0) if windows else t < -1

    t_first = arrival[0]
    minutes = int((arrival[-1] - t_first) // 60)
    # The audio-time line counts the samples the virtual microphone delivered at their nominal
    # rate; the sound server's sample clock runs at its own steady rate against the monotonic
    # clock. Measure that rate (the slope of the minute floors between faults) and remove it.
    slopes = segment_slopes(minute_floors(arrival, offset, ~in_fault(arrival), t_first, minutes),
                            faults, t_first)  # fmt: skip
    rate = float(np.median(slopes)) if slopes else 0.0
    offset = offset - rate * (arrival - t_first)
    recoveries = [recovery(arrival, index, offset, f, windows) for f in faults]
    # a fault's window lasts until the show is back (+1 s), when that is later than back + 3 s
    windows = [(a, max(b, f[2] + r[0] + 1.0) if np.isfinite(r[0]) else b)
               for (a, b), f, r in zip(windows, faults, recoveries)]  # fmt: skip
    clean = ~in_fault(arrival)
    # lateness: the offset minus the floor of its clean minute (its most punctual frame)
    floors = minute_floors(arrival, offset, clean, t_first, minutes)
    lateness = np.full(len(arrival), np.nan)
    for m, floor in floors:
        sel = (arrival >= t_first + m * 60) & (arrival < t_first + (m + 1) * 60) & clean
        lateness[sel] = offset[sel] - floor
    drifts = [d * 600 * 1e3 for d in segment_slopes(floors, faults, t_first)]  # ms per 10 min
    # skipped frames the receiver saw (index jumps), inside and outside the fault windows
    jump = np.diff(index) - 1
    at = arrival[1:]
    skipped_out = int(jump[(jump > 0) & ~in_fault(at)].sum())
    skipped_in = int(jump[(jump > 0) & in_fault(at)].sum())
    backwards = int((jump < -1).sum())
    st = s["stats"]
    rss_arr = np.array(rss)
    rss_arr = rss_arr[rss_arr[:, 0] >= 60]  # after the first minute (loading, warm-up)

    def grown(col: int, rows: np.ndarray) -> float:
        return float(rows[-1, col] - rows[0, col]) if len(rows) > 1 else float("nan")

    growth = grown(1, rss_arr)
    second_half = rss_arr[rss_arr[:, 0] >= rss_arr[:, 0].max() / 2]
    growth_half = grown(1, second_half)
    anon = "n/a"  # a --raw file of an older run has VmRSS only
    if rss_arr.shape[1] > 2:
        anon = f"{grown(2, rss_arr):.1f} / {grown(2, second_half):.1f}"
    # the growth in the 10-s steps that overlap a fault (its start .. 30 s after the audio back)
    step = np.diff(rss_arr[:, 1])
    near = np.array([any(t0 < b + 30 and t1 > a - FAULT_BEFORE_S for _, a, b in faults)
                     for t0, t1 in zip(rss_arr[:-1, 0], rss_arr[1:, 0])], bool)  # fmt: skip
    at_faults = float(step[near].sum()) if len(step) else float("nan")
    rows = [
        ("minutes of audio (live's audio time)", f"{st['audio_time'] / 60:.1f}", ""),
        ("input overflows", str(st["overflows"]), "0"),
        ("frames skipped outside the fault windows (receiver)", str(skipped_out), "0"),
        ("frames skipped in the fault windows (receiver / live, all)",
         f"{skipped_in} / {st['skipped']}", ""),
        ("stalls / gaps / device losses seen", f"{st['stalls']}/{st['gaps']}/{st['outages']}",
         "2/1+/1"),
        ("OSC send errors per target", ", ".join(f"{n}" for _, n in st["target_errors"]),
         "0, >0"),
        ("RSS growth after the first minute (MB)", f"{growth:.1f}", "< 5"),
        ("  of it within 30 s of a fault / elsewhere (MB)",
         f"{at_faults:.1f} / {growth - at_faults:.1f}", ""),
        ("RSS growth over the second half (MB)", f"{growth_half:.1f}", ""),
        ("RssAnon (heap) growth after the first minute / over the second half (MB)", anon, ""),
    ]  # fmt: skip
    if backwards:
        rows.append(("index went backwards (times)", str(backwards), "0"))
    rates = []
    for m in range(minutes):
        lo, hi = t_first + m * 60, t_first + (m + 1) * 60
        n = int(((arrival >= lo) & (arrival < hi)).sum())
        fault = any(a < hi and b > lo for a, b in windows)
        rates.append((m, n / 60.0, fault))
    clean = [r for _, r, f in rates if not f]
    every = [r for _, r, _ in rates]
    rows.append(
        (
            "frames/s per minute without a fault: min, max",
            f"{min(clean):.2f}, {max(clean):.2f}" if clean else "n/a",
            "24.75..25.25",
        )
    )
    rows.append(("frames/s per minute, fault minutes included: min, max",
                 f"{min(every):.2f}, {max(every):.2f}" if every else "n/a", ""))  # fmt: skip
    for m0 in range(0, max(minutes, 1), 10):
        sel = (arrival >= t_first + m0 * 60) & (arrival < t_first + (m0 + 10) * 60)
        sel &= ~np.isnan(lateness)
        if sel.sum() > 100:
            p50, p99 = np.percentile(lateness[sel], [50, 99]) * 1e3
            rows.append((f"lateness p50 / p99, minutes {m0}-{min(m0 + 10, minutes)} (ms)",
                         f"{p50:.1f} / {p99:.1f}", ""))  # fmt: skip
    rows.append(("audio-time line against the monotonic clock (ppm, removed below)",
                 f"{-rate * 1e6:+.0f}", ""))  # fmt: skip
    if drifts:
        rows.append(("residual drift of the floor between faults (ms per 10 min)",
                     ", ".join(f"{d:+.1f}" for d in drifts), ""))  # fmt: skip
    for (name, start, back), (back_s, shift, silent) in zip(faults, recoveries):
        rows.append(
            (f"after {name}: back on time (s after the audio returned)", f"{back_s:.2f}", "<= 1")
        )
        rows.append((f"after {name}: audio-time shift (s), fault {back - start:.1f} s, "
                     f"first frame {silent:.2f} s after its start", f"{shift:+.2f}", ""))  # fmt: skip
    for m in range(10, minutes + 1, 10):  # the live's own latency, cumulative
        upto = [v for t, v in stats if t <= t_first + m * 60 and v]
        if upto:
            rows.append((f"live latency p50 / p99 ADC->send, cumulative to minute {m} (ms)",
                         f"{upto[-1][7]:.1f} / {upto[-1][8]:.1f}", ""))  # fmt: skip
    rows.append(("live latency p99 / max of the whole run (ms, summary)",
                 f"{st['latency_p99_ms']:.1f} / {st['latency_max_ms']:.0f}", ""))  # fmt: skip
    rows.append(
        ("frames sent late after stalls (live, not in its percentiles)", str(st["late_sent"]), "")
    )
    rows.append(("load average at start / end", f"{load_start[0]:.2f} / {load_end[0]:.2f}", ""))
    print(
        f"soak: {args.minutes:g} minutes of livedance live with the window on Xvfb, "
        f"{os.cpu_count()} CPUs, model {s['model']}, window {s['window_fps']:.0f} fps"
    )
    w = max(len(r[0]) for r in rows)
    print(f"{'measure':<{w}}  {'value':>16}  {'target':>12}")
    print(f"{'-' * w}  {'-' * 16}  {'-' * 12}")
    for name, value, target in rows:
        print(f"{name:<{w}}  {value:>16}  {target:>12}")
    print("frames per second in each minute (* = a fault in that minute): "
          + " ".join(f"{r:.2f}{'*' if f else ''}" for _, r, f in rates))  # fmt: skip
    anon = rss_arr.shape[1] > 2
    print("RSS (MB, VmRSS" + (" / RssAnon" if anon else "") + ") at minutes 1, 10, 20 ...: "
          + " ".join(f"{m}:" + "/".join(f"{v:.1f}" for v in rss_arr[i, 1:])
                     for m in [1, *range(10, int(rss_arr[:, 0].max() // 60) + 1, 10)]
                     for i in [int(np.argmin(np.abs(rss_arr[:, 0] - m * 60)))]))  # fmt: skip


if __name__ == "__main__":
    import faulthandler

    faulthandler.dump_traceback_later(float(os.environ.get("SOAK_WATCHDOG_S", "1e9")), exit=True)
    main()
