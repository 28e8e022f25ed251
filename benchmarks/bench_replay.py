"""Replay speed as a multiple of real time for a 3-minute song, with and without video.

    .venv/bin/python benchmarks/bench_replay.py [--seconds 180] [--model PATH] [--runs 3] [--no-video]

Targets: >= 100x real time without video, >= 2x with video (640x360). One model thread. The
figure without video is the median of ``--runs`` replays in this process (the model loaded
once, as a replay of many songs has it); the load average is printed with the table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from livedance.model import DEFAULT_MODEL  # noqa: E402
from livedance.model.dancer import load_dancer  # noqa: E402
from livedance.run.replay import replay_song, write_outputs  # noqa: E402

SONG = ROOT.parent / "shared" / "data" / "dwm" / "DANCE_C_2" / "audio.mp3"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=180.0, help="length of the span to replay")
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--song", default=str(SONG))
    ap.add_argument("--runs", type=int, default=3, help="replays without video (median)")
    ap.add_argument("--no-video", action="store_true", help="skip the replay with video")
    args = ap.parse_args()
    dancer = load_dancer(args.model)
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        times = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            rep = replay_song(args.song, dancer, duration=args.seconds, progress=False)
            write_outputs(rep, dancer, Path(tmp) / "a.npz", None, progress=False)
            times.append(time.perf_counter() - t0)
        plain = statistics.median(times)
        video = None
        if not args.no_video:
            t0 = time.perf_counter()
            rep = replay_song(args.song, dancer, duration=args.seconds, progress=False)
            write_outputs(rep, dancer, Path(tmp) / "b.npz", Path(tmp) / "b.mp4", progress=False)
            video = time.perf_counter() - t0
    secs = rep.audio_seconds
    print(f"replay of {secs:.0f} s of {Path(args.song).name} with {Path(args.model).name} "
          f"(load average {load_start:.2f} at start, {os.getloadavg()[0]:.2f} at end, "
          f"{os.cpu_count()} CPUs)")  # fmt: skip
    print(f"{'mode':<36} {'seconds':>8} {'x real time':>12} {'target':>8}")
    runs = ", ".join(f"{secs / t:.0f}" for t in times)
    print(f"{'poses only (.npz), median of ' + str(args.runs):<36} {plain:>8.2f} "
          f"{secs / plain:>12.1f} {'100x':>8}   (runs: {runs}x)")  # fmt: skip
    if video is not None:
        print(f"{'poses + video 640x360 (.mp4)':<36} {video:>8.2f} {secs / video:>12.1f} {'2x':>8}")


if __name__ == "__main__":
    main()
