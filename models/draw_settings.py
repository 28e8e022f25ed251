"""A copy of a checkpoint with other draw settings: the weights of the priors on the piece draw
(the live step's only), every tensor unchanged, so that a form in the model card's tables of
draw settings can be judged without training it.

    .venv/bin/python models/draw_settings.py BASE OUT KEY=VALUE [KEY=VALUE ...]

For example the genre prior at full strength of "The genre prior at full strength (stop 32)":

    .venv/bin/python models/draw_settings.py models/lstm-sa-sampling-dwm23.pt /tmp/g10.pt \\
        piece_genre=10
    .venv/bin/livedance eval --sampling-section /tmp/g10.md --seeds 10 --model /tmp/g10.pt

(``--sampling-section`` rewrites that section of the file it is given: copy docs/results.md
there first.) A prior can only be re-weighted, not turned on or off: its tables are built by
training. Bad input gets one ``livedance: error:`` line and exit code 2; OUT is written
atomically.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.atomic import atomic_path, check_writable_dir  # noqa: E402
from livedance.errors import ConfigError, LivedanceError  # noqa: E402
from livedance.model.checkpoint import _torch_load, load_checkpoint  # noqa: E402
from livedance.model.config import DRAW_PRIORS, DRAW_SETTINGS  # noqa: E402


def parse_settings(items: list[str]) -> dict[str, float]:
    """``KEY=VALUE`` items -> {key: value}; ConfigError naming the item for anything else."""
    out: dict[str, float] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or key not in DRAW_SETTINGS:
            raise ConfigError(
                f"{item!r} is not KEY=VALUE with KEY a draw setting ({', '.join(DRAW_SETTINGS)})"
            )
        try:
            out[key] = float(value)
        except ValueError:
            raise ConfigError(f"{item!r}: {value!r} is not a number") from None
    return out


def with_draw_settings(base: str | Path, out: str | Path, settings: dict[str, float]) -> Path:
    """Write ``base`` with ``settings`` (``parse_settings``) in its model settings to ``out``,
    every tensor and record unchanged; returns ``out``. ConfigError for a value ModelConfig
    refuses or a prior turned on or off; CheckpointError for an unreadable ``base``."""
    check_writable_dir(out)  # fail before the work, not after it
    base_ck = load_checkpoint(base, reader="numpy")  # a readable checkpoint, or its error
    old = base_ck.config
    for key, value in settings.items():
        if key in DRAW_PRIORS and (getattr(old, key) > 0) != (value > 0):
            raise ConfigError(
                f"{key}={value:g}: {key} is {getattr(old, key):g} in {base}; a prior can be "
                "re-weighted here, not turned on or off (its tables are built by training)"
            )
    try:
        new = dataclasses.replace(old, **settings)  # ModelConfig's own checks
    except ValueError as err:
        raise ConfigError(
            f"{', '.join(f'{k}={v:g}' for k, v in settings.items())}: {err}"
        ) from None
    raw = _torch_load(Path(base))
    raw["model_args"] = new.to_dict()
    import torch

    with atomic_path(out) as tmp:
        torch.save(raw, tmp)
    return Path(out)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) < 3:
        print("livedance: error: give BASE, OUT and at least one KEY=VALUE (usage: "
              "models/draw_settings.py BASE OUT KEY=VALUE [KEY=VALUE ...])", file=sys.stderr)  # fmt: skip
        return 2
    try:
        settings = parse_settings(args[2:])
        path = with_draw_settings(args[0], args[1], settings)
    except LivedanceError as err:
        print(f"livedance: error: {err}", file=sys.stderr)
        return 2
    changed = ", ".join(f"{k} {v:g}" for k, v in settings.items())
    print(f"{args[0]} -> {path} ({changed})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
