"""``livedance train``: train a dance model on a dataset."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from livedance.cli.options import add_quiet, number_type, seed_type

# PyTorch's CPU kernels that training runs on (``ATEN_CPU_CAPABILITY``) where the CPU has them
# and the environment names none. PyTorch takes the widest a CPU has, and its AVX-512 kernels
# round otherwise than its AVX2 ones: the shipped models were trained on AVX2, and on an AVX-512
# machine the same config gave another model (its first epoch's loss 6.086623478 against
# 6.086623597) until the kernels were pinned (models/README.md, "make train on another CPU").
KERNELS = "avx2"

# livedance.model.network.ARCHS, written out so that building the parser needs no torch
# (tests/test_cli.py checks that they agree).
ARCHS: tuple[str, ...] = ("lstm-sa", "lstm", "am", "sa", "cnn")


def cpu_flags(cpuinfo: str | os.PathLike = "/proc/cpuinfo") -> set[str]:
    """The CPU's feature flags (Linux's ``/proc/cpuinfo``), empty where that cannot be read."""
    try:
        text = Path(cpuinfo).read_text(errors="replace")
    except OSError:
        return set()
    line = next((ln for ln in text.splitlines() if ln.startswith("flags")), "")
    return set(line.partition(":")[2].split())


def pin_kernels(environ=os.environ, flags: set[str] | None = None) -> str | None:
    """Set ``ATEN_CPU_CAPABILITY`` to ``KERNELS`` where the CPU has AVX2 and it is not set
    already (a user's own choice is kept), before PyTorch runs a kernel (it reads it then);
    returns what it set, or None."""
    if "ATEN_CPU_CAPABILITY" in environ or KERNELS not in (cpu_flags() if flags is None else flags):
        return None
    environ["ATEN_CPU_CAPABILITY"] = KERNELS
    return KERNELS


def _run(args: argparse.Namespace) -> int:
    pin_kernels()  # first: before any PyTorch kernel of this process
    from livedance.train.config import RunConfig, TrainConfig, load_config
    from livedance.train.loop import loss_plot_path, run_training

    run = load_config(args.config) if args.config else RunConfig()
    overrides = {}
    if args.epochs is not None:
        overrides["epochs"] = args.epochs
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.max_minutes is not None:
        overrides["max_minutes"] = args.max_minutes
    if overrides:
        run.train = TrainConfig(**{**run.train.to_dict(), **overrides})
    arch = args.arch or run.model.get("arch", "lstm-sa")
    out = Path(args.out) if args.out else Path("models") / f"{arch}.pt"
    if out.suffix != ".pt":
        from livedance.errors import OutputError

        raise OutputError(
            f"unknown checkpoint extension {out.suffix or '(none)'!r} for {out}: use .pt"
        )
    path = run_training(args.data, arch, run, out, progress=not args.quiet, fps=args.fps)
    print(f"wrote {path} and {loss_plot_path(path)}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        description="Train a dance model (LSTM-SA or a baseline) on a Dance-with-Melody or "
        "OpenPose JSON dataset and write a checkpoint plus a loss-curve PNG next to it.",
    )
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument(
        "--arch",
        choices=ARCHS,
        default=None,
        help="architecture (default: the config's, else lstm-sa)",
    )
    p.add_argument("--config", help="TOML config file (see configs/)")
    p.add_argument("--out", help="checkpoint path (default: models/ARCH.pt)")
    p.add_argument(
        "--epochs",
        type=number_type("--epochs", lo=1, hi=10**6, integer=True),
        help="override the config's epochs",
    )
    p.add_argument("--seed", type=seed_type(), help="override the config's seed")
    p.add_argument(
        "--max-minutes",
        type=number_type("--max-minutes", lo=0, hi=10**6, lo_open=True),
        help="stop training after this many minutes",
    )
    p.add_argument(
        "--fps",
        type=number_type("--fps", lo=0, hi=1000, lo_open=True),
        default=25.0,
        help="frame rate of OpenPose data",
    )
    add_quiet(p)
    p.set_defaults(func=_run)
