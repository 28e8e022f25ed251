"""Judge a recipe over several trainings: issue 11's targets over the dance's seeds, for each
checkpoint and over each recipe's, as ``livedance eval --sampling-section`` judges one.

    .venv/bin/python models/trainings.py [NAME=]CHECKPOINT[,CHECKPOINT...] ... [--seeds N]

A training's own seed moves the figures as much as most recipe changes do (the model card's "A
waltz at any tempo (stop 41)": seed 1 of the shipped recipe, FID_k 1.8x against 1.4x, the songs
differ 0.94x against 1.06x), so a recipe is judged over two or more trainings (the checkpoints of
``livedance train`` with the config's ``seed`` changed). For each checkpoint, over the dance's
seeds 0 .. N-1, the study prints each target's mean (lowest-highest) and on how many seeds it is
met, as the eval's targets table does (``sampled.seed_figures``: the same dances, so a
checkpoint's figures are its eval's column, bit for bit); every held-out song's genre, with the
songs danced out of their genre and on how many seeds; and the same pooled over the seeds of
every training of a recipe (an argument ``NAME=A.pt,B.pt``). About 3 minutes a checkpoint at 20
seeds.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.cli.main import Parser, run_study  # noqa: E402
from livedance.data.dwm import GENRE_NAMES  # noqa: E402
from livedance.errors import LivedanceError  # noqa: E402
from livedance.eval import genre as G  # noqa: E402
from livedance.eval import harness as ev  # noqa: E402
from livedance.eval.sampled import TEMPERATURES, memo_generate, seed_figures, spread  # noqa: E402
from livedance.model.dancer import load_dancer  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
SEEDS = 20
COLUMNS = [  # (heading, figure, format, unit)
    ("FID_k", "fid", ".1f", "x"),
    ("speed", "speed", ".2f", "x"),
    ("jerk", "jerk", ".2f", "x"),
    ("songs differ", "div", ".2f", "x"),
    ("scoreRatio", "ratio", ".3f", ""),
    ("songs' genre", "genre", ".1f", ""),
    ("switches within 10 s", "switches", ".1f", ""),
]


def judge(dancer, test: list, held: list, reference, clf, seeds: int, log=print):
    """One checkpoint's figures over seeds 0 .. seeds-1 (``seed_figures``) at the eval's first
    temperature, as its targets table has them, and its held-out songs' labels, seed by seed."""
    dancer.temperature = TEMPERATURES[0]
    names = dancer.feature_config.names
    real = ev.evaluate_dances([s.poses for s in test], test, reference, names)
    generate = memo_generate(dancer)
    figs, labels = [], []
    for k in range(seeds):
        got: list[str] = []
        figs.append(seed_figures(lambda f, k=k: generate(f, k), clf, test, held, reference,
                                 names, real, labels_out=got))  # fmt: skip
        labels.append(got)
        log(f"  seed {k}: genre {figs[-1]['genre']:.0f} of {len(held)}, "
            f"songs differ {figs[-1]['div']:.2f}x")  # fmt: skip
    return figs, labels


def missed(labels: list[list[str]], held: list) -> str:
    """The held-out songs danced out of their genre, as what and on how many seeds."""
    count = Counter(
        (s.name, a) for got in labels for a, s in zip(got, held) if a != s.genre and s.genre != "T"
    )
    out = [f"{name} as {GENRE_NAMES.get(a, a)} x{n}" for (name, a), n in sorted(count.items())]
    return ", ".join(out) or "none"


def rows(name: str, figs: list[dict], labels: list[list[str]], held: list) -> list[str]:
    """The table's cells for one training (or the pool)."""
    cells = [name] + [spread(figs, key, fmt, unit) for _, key, fmt, unit in COLUMNS]
    cells.append(f"{int(sum(f['every_genre'] for f in figs))} of {len(figs)}")
    cells.append(missed(labels, held))
    return cells


def table(recipes: list[tuple[str, list[tuple[str, list, list]]]], held: list) -> list[str]:
    """The markdown table: for each recipe ``(name, [(training, figs, labels), ...])`` a row per
    training and, with more than one, a row of their seeds pooled."""
    head = [h for h, *_ in COLUMNS] + ["every song's genre (seeds)", "danced out of genre"]
    lines = ["| training | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    body = []
    for recipe, results in recipes:
        body += [rows(n, f, lab, held) for n, f, lab in results]
        if len(results) > 1:
            pool_f = [x for _, f, _ in results for x in f]
            pool_l = [x for *_, lab in results for x in lab]
            body.append(rows(f"{recipe}: all {len(results)} trainings", pool_f, pool_l, held))
    return lines + ["| " + " | ".join(r) + " |" for r in body]


def parse_recipe(arg: str) -> tuple[str, list[str]]:
    """``[NAME=]CHECKPOINT[,CHECKPOINT...]`` -> (name, checkpoints); the name defaults to the
    first checkpoint's file name."""
    name, _, paths = arg.rpartition("=") if "=" in arg else ("", "", arg)
    files = [x for x in paths.split(",") if x]
    if not files:
        raise LivedanceError(f"{arg!r}: give a checkpoint ([NAME=]CHECKPOINT[,CHECKPOINT...])")
    return name or Path(files[0]).name, files


def study(args: list[str], data: str, seeds: int) -> None:
    started = time.perf_counter()
    recipes = [parse_recipe(a) for a in args]
    dancers = {}  # every file is read, and a bad one named, before the work
    for _, files in recipes:
        for path in files:
            dancers[path] = load_dancer(path)
            if not dancers[path].samples:
                raise LivedanceError(f"{path}: not a sampling model (its dance has no seeds)")
    split, test = ev.load_split(data, "test")
    test = list(test)
    held = test + list(split.val)
    sk, fps = split.train[0].skeleton, split.train[0].fps
    reference = ev.build_reference(split.train, sk, fps)
    clf = G.fit([q.poses for q in split.train], [q.genre for q in split.train], sk, fps)
    results = []
    for name, files in recipes:
        results.append((name, []))
        for path in files:
            print(f"{path}: seeds 0-{seeds - 1}", flush=True)
            figs, labels = judge(dancers[path], test, held, reference, clf, seeds,
                                 log=lambda m: print(m, flush=True))  # fmt: skip
            results[-1][1].append((Path(path).name, figs, labels))
    print()
    print(f"Issue 11's targets over seeds 0-{seeds - 1} of each training: the mean (lowest-highest)"
          " and on how many seeds each is met; the held-out songs' genre from motion "
          f"({len(held)} songs, validation and test).")  # fmt: skip
    print()
    print("\n".join(table(results, held)))
    print(f"\n{(time.perf_counter() - started) / 60:.1f} min")


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="models/trainings.py", description=__doc__.split("\n")[0])
    p.add_argument(
        "recipes", nargs="+", metavar="[NAME=]CHECKPOINT[,CHECKPOINT...]",
        help="a recipe's sampling checkpoints, one per training, pooled under NAME",
    )  # fmt: skip
    p.add_argument("--seeds", type=int, default=SEEDS, help=f"seeds of the dance (default {SEEDS})")
    p.add_argument("--data", default=str(DATA))
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error(f"--seeds {args.seeds}: give at least 1")
    return run_study(lambda: study(args.recipes, args.data, args.seeds))


if __name__ == "__main__":
    sys.exit(main())
