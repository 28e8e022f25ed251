"""A copy of a piece checkpoint with the phase prior on: its table built from the training
dances as ``livedance train`` builds it, every other tensor unchanged, so that the prior can be
judged without training again ("The dance's tempo (stop 35)" in models/README.md).

    .venv/bin/python models/phase_table.py BASE OUT piece_phase=W [piece_phase_member=M]
        [--data DIR]

The phase prior (``ModelConfig.piece_phase``) reads where in its dance's bar each codebook row
starts and ends (``pieces.piece_phases``). Its table is built by training, like the other
priors' tables, so ``models/draw_settings.py`` cannot turn it on. This script fits the codebook
again on the checkpoint's training songs (``fit_pieces``, the checkpoint's seed), checks that it
is the stored one bit for bit (so that every row's training window is known), and writes the
table with it. For example the form judged in the model card:

    .venv/bin/python models/phase_table.py models/lstm-sa-sampling-dwm23.pt /tmp/p.pt \\
        piece_phase=200 piece_phase_member=1000
    .venv/bin/python models/tempo_study.py /tmp/p.pt --seeds 5

About 20 s. Bad input gets one ``livedance: error:`` line and exit code 2; OUT is written
atomically.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "models"))

from draw_settings import parse_settings  # noqa: E402

from livedance.atomic import atomic_path, check_writable_dir  # noqa: E402
from livedance.cli.main import Parser  # noqa: E402
from livedance.errors import CheckpointError, ConfigError, LivedanceError  # noqa: E402
from livedance.model.checkpoint import _torch_load, load_checkpoint  # noqa: E402
from livedance.model.pieces import fit_pieces  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
KEYS = ("piece_phase", "piece_phase_member")


def parse_weights(items: list[str]) -> dict[str, float]:
    """``KEY=VALUE`` items of ``KEYS`` -> {key: value} (``draw_settings.parse_settings``);
    ConfigError naming the item otherwise, or where piece_phase is not above 0."""
    out = parse_settings(items)
    other = [k for k in out if k not in KEYS]
    if other:
        raise ConfigError(f"{', '.join(other)}: only {', '.join(KEYS)} here (models/draw_settings.py "
                          "sets the others)")  # fmt: skip
    if not out.get("piece_phase", 0.0) > 0:
        raise ConfigError("give piece_phase=W with W above 0 (the prior's weight)")
    return out


def build_table(ck, data: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The phase prior's tables of checkpoint ``ck`` (``train.loop.phase_tables``), built as
    ``livedance train`` builds them from the training songs its record names; CheckpointError if
    the codebook fitted again is not the stored one."""
    from livedance.eval.harness import load_split
    from livedance.train.loop import grounded, phase_tables, prepare

    tc = ck.training.get("train_config") or {}
    names = (ck.training.get("sequences") or {}).get("train")
    if not names or "seed" not in tc:
        raise CheckpointError(f"{ck.path}: no training record to build the table from")
    split, _ = load_split(str(data), "test")
    by_name = {s.name: s for s in [*split.train, *split.val, *split.test]}
    missing = [n for n in names if n not in by_name]
    if missing:
        raise CheckpointError(f"{data}: the training songs {', '.join(missing)} are not there")
    train = [by_name[n] for n in names]
    if tc.get("ground_data"):
        train = grounded(train)
    cfg = ck.config
    tr = prepare(train, ck.norm, ck.skeleton, *cfg.context_form)
    poses, masks = [d.poses.numpy() for d in tr], [d.mask.numpy() for d in tr]
    book, index = fit_pieces(poses, masks, cfg.pieces, cfg.piece_length, seed=int(tc["seed"]),
                             members=cfg.piece_members, return_index=True)  # fmt: skip
    if not np.array_equal(book, ck.weights["piece_book"]):
        raise CheckpointError(f"{ck.path}: its codebook is not the one its training songs give")
    return phase_tables(tr, index, ck.skeleton, ck.norm, train[0].fps, cfg.piece_length)


def with_phase_table(base: str | Path, out: str | Path, weights: dict[str, float],
                     data: str | Path = DATA) -> Path:  # fmt: skip
    """Write ``base`` with the phase prior at ``weights`` (``parse_weights``) and its table to
    ``out``; returns ``out``."""
    check_writable_dir(out)  # fail before the work, not after it
    ck = load_checkpoint(base, reader="numpy")
    if not ck.config.pieces:
        raise ConfigError(f"{base}: the phase prior needs a piece model")
    try:
        dataclasses.replace(ck.config, **weights)  # ModelConfig's own checks
    except ValueError as err:
        raise ConfigError(f"{', '.join(f'{k}={v:g}' for k, v in weights.items())}: {err}") from None
    raw = _torch_load(Path(base))
    table, bars = build_table(ck, data)
    import torch

    raw["model_args"] = {**raw["model_args"], **weights}
    raw["state_dict"]["piece_phase"] = torch.from_numpy(table)
    raw["state_dict"]["phase_genres"] = torch.from_numpy(bars)
    with atomic_path(out) as tmp:
        torch.save(raw, tmp)
    load_checkpoint(out, reader="numpy")  # it reads back as a checkpoint
    return Path(out)


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="models/phase_table.py", description=__doc__.split("\n")[0])
    p.add_argument("base")
    p.add_argument("out")
    p.add_argument("weights", nargs="+", help="piece_phase=W [piece_phase_member=M]")
    p.add_argument("--data", default=str(DATA))
    args = p.parse_args(argv)
    try:
        weights = parse_weights(args.weights)
        path = with_phase_table(args.base, args.out, weights, args.data)
    except (LivedanceError, OSError) as err:
        print(f"livedance: error: {err}", file=sys.stderr)
        return 2
    print(f"{args.base} -> {path} ({', '.join(f'{k} {v:g}' for k, v in weights.items())})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
