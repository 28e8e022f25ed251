"""Per-step latency of ``Dancer.step`` per architecture on one CPU thread, and generation speed.

For each architecture (the paper's sizes: 3+3 LSTM layers of 128, lookback 15), times
``--steps`` single-frame steps through the ``Dancer`` (raw features in, poses in metres out, as
live use does) and reports p50 / p99 / max in milliseconds, plus ``Dancer.generate`` on
``--seconds`` of music as a multiple of real time at 25 fps. The ``lstm-sa-mdn`` row is the
sampling LSTM-SA of the shipped model's sizes (mixture head of 8, music context of 37 lags,
sampling at temperature 1 inside the compiled step; target p99 < 1 ms). The recurrent architectures step in
numpy (``livedance.model.faststep``, what ``Dancer`` uses); the ``lstm-sa/torch`` row times the same
network on ``DanceModel.step`` for comparison. Weights are random unless
``--model`` points at a checkpoint (timing does not depend on the weights). The features are
seeded noise unless ``--song`` gives a song, whose features (the file extractor's, through the
feature cache) are stepped instead, repeated where the song is shorter than the steps: the
draw's priors that read the music's genre then act as they do live (the shipped model's phase
prior only while a waltz is heard). ``--rate R`` plays that song R times as fast (its features
stretched, ``train.augment.stretch_features``), so that the shipped model's tempo clock
(``livedance.model.clock``) steps the network about R times a frame once it has read
the rate, as live. ``--tempo-rate R`` sets the rate by hand (``Dancer.fixed_tempo``, live's
``--tempo-rate``): the network is stepped R times a frame from the first (2, the most a
performer may set, is the dearest). Targets for ``lstm-sa``: p99 < 2 ms, generation >= 200x real time.

    .venv/bin/python benchmarks/bench_step.py [--steps 10000] [--archs lstm-sa,cnn]
    .venv/bin/python benchmarks/bench_step.py --model models/lstm-sa-sampling-dwm23.pt \
        --no-torch --steps 5000 --song ../shared/data/dwm/DANCE_W_14/audio.mp3 [--rate 1.25]
    .venv/bin/python benchmarks/bench_step.py --model models/lstm-sa-sampling-dwm23.pt \
        --no-torch --steps 5000 --tempo-rate 2

The machine is shared: run it when it is quiet, and read ``load`` in the header.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.data.cache import cached_features  # noqa: E402
from livedance.errors import LivedanceError  # noqa: E402
from livedance.features import FeatureConfig  # noqa: E402
from livedance.model.checkpoint import Normalisation, save_checkpoint  # noqa: E402
from livedance.model.clock import fixed_rate  # noqa: E402
from livedance.model.dancer import load_dancer  # noqa: E402
from livedance.model.network import ARCHS, DanceModel, ModelConfig  # noqa: E402
from livedance.model.poses import pose_channel_names  # noqa: E402
from livedance.skeleton import DWM23  # noqa: E402
from livedance.train.augment import stretch_features  # noqa: E402

FPS = 25.0


SAMPLING = {"mixtures": 8, "context": 37}  # the shipped sampling model's sizes
SAMPLING_ROW = "lstm-sa-mdn"


def random_checkpoint(arch: str, path: Path) -> Path:
    fc = FeatureConfig()
    p = len(pose_channel_names(DWM23))
    torch.manual_seed(0)
    extra = SAMPLING if arch == SAMPLING_ROW else {}
    arch = "lstm-sa" if arch == SAMPLING_ROW else arch
    model = DanceModel(ModelConfig(arch=arch, n_features=fc.dim, pose_dim=p, **extra))
    norm = Normalisation(
        np.zeros(fc.dim, np.float32),
        np.ones(fc.dim, np.float32),
        np.zeros(p, np.float32),
        np.full(p, 0.1, np.float32),
    )
    return save_checkpoint(path, model, skeleton=DWM23, feature_config=fc, norm=norm)


def bench(
    path: Path,
    steps: int,
    seconds: float,
    fast: bool = True,
    song: Path | None = None,
    rate: float = 1.0,
    tempo_rate: float | None = None,
) -> dict[str, float]:
    dancer = load_dancer(path, threads=1, fast=fast)
    dancer.fixed_tempo = tempo_rate  # kept across the resets
    n = max(steps, 1000)
    if song is None:
        feats = np.random.default_rng(0).normal(size=(n, dancer.feature_config.dim))
    else:
        music = cached_features(song, dancer.feature_config)  # the file extractor's, cached
        if rate != 1.0:  # the song played faster or slower
            fc = dancer.feature_config
            music = stretch_features(music, rate, fc.names, np.zeros(fc.dim), np.ones(fc.dim))
        feats = np.resize(music, (n, dancer.feature_config.dim))
    feats = feats.astype(np.float32)
    for f in feats[:200]:  # warm-up
        dancer.step(f)
    dancer.reset()
    times = np.empty(steps)
    followed = 0  # frames the tempo clock steps at a rate other than 1
    clock = time.perf_counter
    for i in range(steps):
        t = clock()
        dancer.step(feats[i])
        times[i] = clock() - t
        followed += dancer.tempo_rate != 1.0
    n = int(seconds * FPS)
    long = np.resize(feats, (n, feats.shape[1]))
    t = clock()
    dancer.generate(long)
    gen = clock() - t
    ms = times * 1e3
    return {
        "p50": float(np.percentile(ms, 50)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(ms.max()),
        "step_rt": 1e3 / FPS / float(ms.mean()),
        "gen_rt": n / FPS / gen,
        "followed": followed / steps,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--seconds", type=float, default=120.0, help="music for the generate timing")
    ap.add_argument("--archs", default=",".join((SAMPLING_ROW, *ARCHS)))
    ap.add_argument("--model", help="time this checkpoint instead of random weights")
    ap.add_argument("--no-torch", action="store_true", help="skip the PyTorch-step row of lstm-sa")
    ap.add_argument("--song", type=Path, help="step this song's features instead of noise")
    ap.add_argument("--rate", type=float, default=1.0, help="play --song this many times as fast")
    ap.add_argument("--tempo-rate", type=float, help="step at this rate set by hand (0.5-2)")
    args = ap.parse_args(argv)
    if not (args.rate > 0 and np.isfinite(args.rate)) or (args.rate != 1.0 and not args.song):
        print(f"livedance: error: --rate {args.rate} needs --song and a positive number",
              file=sys.stderr)  # fmt: skip
        return 2
    try:
        fixed_rate(args.tempo_rate)  # the rates Dancer.fixed_tempo takes
    except ValueError as err:
        print(f"livedance: error: --tempo-rate: {err}", file=sys.stderr)
        return 2
    load = os.getloadavg()[0]
    music = f"the features of {args.song}" if args.song else "seeded noise as features"
    if args.rate != 1.0:
        music += f" played {args.rate:g} times as fast"
    if args.tempo_rate is not None:
        music += f", the tempo rate set to {args.tempo_rate:g}"
    print(
        f"torch {torch.__version__}, 1 thread, {os.cpu_count()} CPUs, load {load:.2f}, "
        f"{args.steps} steps, {music}"
    )
    print(
        f"{'arch':<13} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'step x rt':>9} "
        f"{'generate x rt':>13}  targets (lstm-sa): p99 < 2 ms, >= 200x"
    )
    with tempfile.TemporaryDirectory() as tmp:
        jobs = (
            [("model", Path(args.model))]
            if args.model
            else [(a, random_checkpoint(a, Path(tmp) / f"{a}.pt")) for a in args.archs.split(",")]
        )
        for name, path in jobs:
            rows = [(name, True)]
            if name in ("lstm-sa", "model") and not args.no_torch:
                rows.append((f"{name}/torch", False))  # the same network on DanceModel.step
            for label, fast in rows:
                try:
                    r = bench(path, args.steps, args.seconds, fast, args.song, args.rate,
                              args.tempo_rate)  # fmt: skip
                except (LivedanceError, OSError) as err:  # an unreadable song or checkpoint
                    print(f"livedance: error: {err}", file=sys.stderr)
                    return 2
                ok = ""
                if label in ("lstm-sa", "model"):
                    ok = "  " + ("PASS" if r["p99"] < 2.0 and r["gen_rt"] >= 200 else "FAIL")
                if label == SAMPLING_ROW:
                    ok = "  " + ("PASS" if r["p99"] < 1.0 else "FAIL") + " (p99 < 1 ms)"
                clock = f"  (the tempo clock off 1 on {r['followed']:.0%})" if r["followed"] else ""
                print(
                    f"{label:<13} {r['p50']:>7.3f} {r['p99']:>7.3f} {r['max']:>7.2f} "
                    f"{r['step_rt']:>8.0f}x {r['gen_rt']:>12.0f}x{ok}{clock}"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
