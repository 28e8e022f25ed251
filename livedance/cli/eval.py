"""``livedance eval``: the metrics, the Table 2 study, the human-rating kit."""

from __future__ import annotations

import argparse

from livedance.cli.options import number_type, seed_type


def _dispatch(args: argparse.Namespace) -> int:
    if args.tabulate:
        from livedance.eval.humankit import tabulate_command

        return tabulate_command(args)
    if args.human_kit:
        from livedance.eval.humankit import human_kit_command

        return human_kit_command(args)
    if args.sampling_section:
        from livedance.eval.sampled import sampling_section_command

        return sampling_section_command(args)
    if args.results:
        from livedance.eval.study import results_command

        return results_command(args)
    if args.train_only:
        from pathlib import Path

        from livedance.eval.study import train_study

        train_study(args.data, Path(args.models_dir), args.minutes, args.jobs, args.retrain)
        return 0
    from livedance.eval.harness import run_eval

    return run_eval(args)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from livedance.model import DEFAULT_MODEL

    p = subparsers.add_parser(
        "eval",
        description="Evaluate a dance model on a dataset split with the paper's metrics "
        "(M1/M2 cosine similarity, scoreRatio) and the field's (beat alignment, FID_k/FID_g, "
        "diversity, motion health), next to controls: ground truth, a static mean pose, "
        "another song's real dance and the model driven by the wrong song.",
    )
    p.add_argument("--model", default=str(DEFAULT_MODEL), help="checkpoint (default: shipped)")
    p.add_argument("--data", default="../shared/data/dwm", help="dataset directory")
    p.add_argument("--split", choices=("train", "val", "test"), default="test")
    p.add_argument(
        "--split-seed", type=seed_type("--split-seed"), default=0, help="seed of the sequence split"
    )
    p.add_argument("--out", help="directory for metrics.json and the PNG figures")
    p.add_argument("--seq", help="sequence drawn in the figures (default: the first)")
    p.add_argument(
        "--clip",
        type=number_type("--clip", lo=0, hi=10**6),
        default=0.0,
        metavar="SECONDS",
        help="judge only the first SECONDS of every song (default: whole songs)",
    )
    p.add_argument(
        "--temperature",
        type=number_type("--temperature", lo=0, hi=10),
        default=1.0,
        help="sampling temperature of a sampling model (default 1; 0: deterministic)",
    )
    p.add_argument(
        "--seed",
        type=seed_type("--seed"),
        default=0,
        help="seed of a sampling model's draws (default 0; the next seed is the second dance "
        "of the two-seed distance)",
    )
    p.add_argument(
        "--no-genre",
        action="store_true",
        help="skip the genre measurements (classifier, held-out songs, genre switch)",
    )
    p.add_argument(
        "--sampling-section",
        metavar="MD",
        help="judge --model (a sampling model) against --baseline and write that section of "
        "MD (docs/results.md) with its figures under --figures; no training",
    )
    p.add_argument(
        "--seeds",
        type=number_type("--seeds", lo=1, hi=100, integer=True),
        default=10,
        metavar="N",
        help="--sampling-section: the targets table also gives each figure's spread over "
        "seeds 0 .. N-1 of the dance (default 10; 1: seed 0 only)",
    )
    p.add_argument(
        "--baseline",
        default=None,
        help="--sampling-section: the deterministic model to compare with "
        "(default: models/lstm-sa-dwm23.pt)",
    )
    p.add_argument(
        "--results",
        metavar="MD",
        help="train all architectures briefly and write the Table 2 report to MD",
    )
    p.add_argument(
        "--models-dir",
        default="models/results",
        help="--results: where the short-budget checkpoints live",
    )
    p.add_argument("--figures", default="docs/figures", help="--results: figure directory")
    p.add_argument(
        "--minutes",
        type=number_type("--minutes", lo=0, hi=10**5, lo_open=True),
        default=7.0,
        help="--results: training budget per model in minutes",
    )
    p.add_argument(
        "--jobs",
        type=number_type("--jobs", lo=1, hi=64, integer=True),
        default=2,
        help="--results: models trained at once",
    )
    p.add_argument(
        "--scorer-epochs",
        type=number_type("--scorer-epochs", lo=1, hi=10**6, integer=True),
        default=200,
        help="--results: most epochs of the learned scoring model",
    )
    p.add_argument(
        "--scorer-minutes",
        type=number_type("--scorer-minutes", lo=0, hi=10**5, lo_open=True),
        default=7.0,
        help="--results: training budget of the learned scoring model",
    )
    p.add_argument(
        "--train-seconds",
        type=number_type("--train-seconds", lo=0, hi=10**5, lo_open=True),
        default=30.0,
        help="--results: seconds of every train song the train columns judge",
    )
    p.add_argument(
        "--train-only",
        action="store_true",
        help="train the --results models into --models-dir and stop (no report)",
    )
    p.add_argument(
        "--retrain", action="store_true", help="--results: retrain even where a checkpoint exists"
    )
    p.add_argument(
        "--human-kit",
        metavar="DIR",
        help="write blind, shuffled videos per method and a rating sheet to DIR",
    )
    p.add_argument(
        "--n",
        type=number_type("--n", lo=1, hi=1000, integer=True),
        default=3,
        help="--human-kit: sequences per method",
    )
    p.add_argument(
        "--seconds",
        type=number_type("--seconds", lo=0, hi=3600, lo_open=True),
        default=20.0,
        help="--human-kit: clip length",
    )
    p.add_argument(
        "--tabulate",
        nargs="+",
        metavar="SHEET",
        help="turn filled rating sheets into the paper's Table 1 layout",
    )
    p.add_argument("--key", help="--tabulate: the kit's key.csv (default: next to the sheet)")
    p.set_defaults(func=_dispatch)
