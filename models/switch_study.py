"""The genre switches of the held-out chains, with what the stream remembers of the first song
taken back to a fresh stream's at the change: what a perfect detector of a change of song could
buy ("The switches: what holds them (stop 33)" in models/README.md).

    .venv/bin/python models/switch_study.py CHECKPOINT [--seeds N] [--reset PART,PART ...]

Each chain of ``livedance.eval.genre.switch_pairs`` (the test songs' six, then the validation
songs' six, as ``livedance eval`` judges them) is danced as one stream through the compiled
step: the first song, then, at the change, the parts of the stream's state named by
``--reset`` set to a fresh stream's (the rest, the network's own state and pose included, goes
on), then the second song. The eval's motion classifier reads the switch delay of each. Prints
each seed's delays and, over the seeds, how many chains of six are followed within 10 s, and on
how many seeds each chain is. With no ``--reset`` the delays are the eval's.

Parts (``PARTS``): ``context`` (the music context's window: the estimator hears only the new
song), ``reading`` (the pace prior's steady genre reading, which the genre prior's ramp reads
too), ``lean`` (the genre hold's lean of the pieces danced), ``pace`` (the pace prior's average
pace). Bad input gets one ``livedance: error:`` line and exit code 2.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.cli.main import Parser  # noqa: E402
from livedance.errors import LivedanceError  # noqa: E402
from livedance.eval import genre as G  # noqa: E402
from livedance.eval import harness as ev  # noqa: E402
from livedance.model.dancer import Dancer, load_dancer  # noqa: E402
from livedance.model.faststep import FastState  # noqa: E402

PARTS = {  # each part's fields of the compiled step's state (FastState)
    "context": lambda name: name.startswith("ctx_"),  # every field of the music context
    "reading": lambda name: name == "genre_avg",
    "lean": lambda name: name == "genre_lean",
    "pace": lambda name: name == "pace",
}
WITHIN_S = 10.0  # issue 11's bound on a switch's delay


def part_fields(state: FastState, parts: tuple[str, ...]) -> list[str]:
    """The names of the fields of ``state`` that ``parts`` (keys of ``PARTS``) cover."""
    return [name for name in vars(state) if any(PARTS[part](name) for part in parts)]


def reset_parts(state: FastState, fresh: FastState, parts: tuple[str, ...]) -> None:
    """Set the ``parts`` (keys of ``PARTS``) of ``state`` to ``fresh``'s, in place."""
    for name in part_fields(state, parts):
        getattr(state, name)[...] = getattr(fresh, name)


def chain_dance(d: Dancer, a, b, seed: int, parts: tuple[str, ...]) -> np.ndarray:
    """Joints of ``a`` then ``b`` (sequences) danced as one stream with ``seed``, ``parts`` of the
    state reset to a fresh stream's at the change."""
    d.reset(seed)
    first, _ = d.run(a.features)
    reset_parts(d.state, d.fast.init_state(), parts)
    second, _ = d.run(b.features)
    return np.concatenate([first, second])


def study(model: str, data: str, seeds: int, parts: tuple[str, ...], log=print) -> np.ndarray:
    """(seeds, chains) delays in seconds of the test then validation chains (inf: never)."""
    split, test = ev.load_split(data, "test")
    groups = [list(test), list(split.val)]
    sk, fps = split.train[0].skeleton, split.train[0].fps
    clf = G.fit([q.poses for q in split.train], [q.genre for q in split.train], sk, fps)
    d = load_dancer(model)
    if d.fast is None:
        raise LivedanceError(f"{model}: its architecture has no compiled step to reset parts of")
    n = len(G.switch_pairs(groups[0]))  # the test chains come first
    out = []
    for seed in range(seeds):
        row = []
        for seqs in groups:
            for i, j in G.switch_pairs(seqs):
                a, b = seqs[i], seqs[j]
                joints = chain_dance(d, a, b, seed, parts)
                row.append(G.switch_delay(clf, joints, len(a.features) / fps, b.genre)[0])
        out.append(row)
        log(f"seed {seed}: " + " ".join(f"{x:3.0f}" for x in row)
            + f"  test {sum(x <= WITHIN_S for x in row[:n])}, "
            f"validation {sum(x <= WITHIN_S for x in row[n:])} within {WITHIN_S:g} s")  # fmt: skip
    return np.array(out)


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="models/switch_study.py", description=__doc__.split("\n")[0])
    p.add_argument("model")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--reset", default="", help=f"parts, comma-separated: {', '.join(PARTS)}")
    p.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "dwm"))
    args = p.parse_args(argv)
    parts = tuple(x for x in args.reset.split(",") if x)
    bad = [x for x in parts if x not in PARTS]
    try:
        if bad or args.seeds < 1:
            raise LivedanceError(
                f"--reset {args.reset!r}: choose among {', '.join(PARTS)}" if bad
                else f"--seeds {args.seeds}: give at least 1"
            )  # fmt: skip
        delays = study(args.model, args.data, args.seeds, parts)
    except (LivedanceError, OSError) as err:
        print(f"livedance: error: {err}", file=sys.stderr)
        return 2
    n = delays.shape[1] // 2
    within = delays <= WITHIN_S
    print(f"reset at the change: {', '.join(parts) or 'nothing'}; over {len(delays)} seeds, "
          f"followed within {WITHIN_S:g} s: test {within[:, :n].sum(1).mean():.2f} of {n}, "
          f"validation {within[:, n:].sum(1).mean():.2f} of {n}")  # fmt: skip
    print("share of seeds per chain: " + " ".join(f"{x:.2f}" for x in within.mean(0)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
