"""How far the songs' difference can go on this data: issue 11's "different songs differ at least
as much as the real dances do", the model card's "The songs' difference: what real motion gives
(stop 43)".

    .venv/bin/python models/difference_ceiling.py [CHECKPOINT] [--seeds N] [--draws N]

The target is the eval's ``diversity`` ratio (``harness.song_diversity``): the mean distance
between the held-out songs' dances' mean kinetic features (standardised by the train split's
windows) over the same of their real dances. Three measurements, on the test split (and the
validation split, of the same make-up, for the first):

1. **Real motion standing in for the dance.** Each held-out song's dance is an excerpt of its
   length from the real dance of a training song, chosen at random (``--draws`` draws, seeded):
   of the song's own genre (a dancer that dances each genre exactly as its training dancers
   did), of any genre, or of a waltz (the majority's fallback). The mean (lowest-highest) ratio
   and on how many draws it is at least 1x.
2. **Which pairs carry it.** The test songs' pairs by their genres (waltz to waltz, cha-cha to
   the others, rumba to the waltzes): the mean distance of the checkpoint's dances over seeds
   0 .. N-1 (default: the shipped model), and of the own-genre stand-ins, over the real dances'.
3. **Where a song is heard as another genre.** For each test song that is not a waltz, its 4-s
   kinetic windows split by what the checkpoint's music genre estimator hears over each
   (``Dancer.music_genre``: its genre on most of the window's frames, or another): the distance
   of the windows' mean from the real test waltzes, for the real dance and the checkpoint's, and
   of the training dances of the song's genre whole (mean, lowest-highest).
4. **The genre set by hand** (``Dancer.fixed_genre``, ``--genre``): each held-out song danced
   with its own genre set, so that the estimator names that genre on every frame (the network,
   the priors and the tempo clock read it as they read the estimator: an estimator never wrong),
   against the estimator's own reading, over the same seeds: the
   songs' difference and its rumba and cha-cha pairs, every held-out song's genre from motion
   (the eval's classifier), FID_k over the real dances', and the test chains' switches within
   10 s (the eval's chains of two test songs as one stream, the second song's genre set at the
   change, as a performer would send ``/livedance/control/genre``).

About 3 minutes at 20 seeds on two cores.
"""

from __future__ import annotations

import itertools
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.cli.main import Parser, run_study  # noqa: E402
from livedance.errors import LivedanceError  # noqa: E402
from livedance.eval import genre as G  # noqa: E402
from livedance.eval import harness as ev  # noqa: E402
from livedance.eval import metrics  # noqa: E402
from livedance.eval.sampled import memo_generate  # noqa: E402
from livedance.model.dancer import Dancer, load_dancer  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
MODEL = ROOT / "models" / "lstm-sa-sampling-dwm23.pt"
SEEDS = 5
DRAWS = 200
WINDOW_S, HOP_S = 4.0, 2.0  # metrics.kinetic_features' windows
PAIRS = (("waltz to waltz", "WW"), ("cha-cha to the others", "C*"), ("rumba to the waltzes", "RW"))


def song_means(kinetic: list[np.ndarray], reference) -> np.ndarray:
    """(n, F): each dance's mean kinetic window (``kinetic[i]``: dance i's windows), standardised
    by the train split's windows, as ``harness.song_diversity`` takes them."""
    return np.concatenate(
        metrics.normalise_like(reference.kinetic, *[k.mean(0, keepdims=True) for k in kinetic])[1:]
    )


def pair_distances(means: np.ndarray) -> dict[tuple[int, int], float]:
    """{(i, j): distance} over every pair i < j of the rows of ``means``."""
    return {
        (i, j): float(np.linalg.norm(means[i] - means[j]))
        for i, j in itertools.combinations(range(len(means)), 2)
    }


def in_class(code: str, a: str, b: str) -> bool:
    """Whether a pair of genres ``a``, ``b`` is in a ``PAIRS`` class: ``WW`` a waltz pair, ``RW``
    a rumba and a waltz, ``C*`` a cha-cha and any other song."""
    x, y = code
    return (a == x and (y == "*" or b == y)) or (b == x and (y == "*" or a == y))


def class_ratio(got: dict, real: dict, genres: list[str], code: str) -> float:
    """The mean distance of the pairs of class ``code`` in ``got`` over the same in ``real``
    (``pair_distances``); nan where the songs have no such pair."""
    keys = [k for k in real if in_class(code, genres[k[0]], genres[k[1]])]
    if not keys:
        return float("nan")
    return float(np.mean([got[k] for k in keys]) / np.mean([real[k] for k in keys]))


def excerpt(poses: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """A random excerpt of ``n`` frames of ``poses`` (all of it where it is shorter)."""
    if len(poses) <= n:
        return poses
    start = int(rng.integers(0, len(poses) - n + 1))
    return poses[start : start + n]


def stand_ins(seqs: list, train: list, which: str, rng: np.random.Generator) -> list[np.ndarray]:
    """One draw of real motion for each song of ``seqs``: an excerpt of its length from a random
    training dance of its own genre (``which`` ``"own"``), of any genre (``"any"``) or a waltz
    (``"waltz"``)."""
    out = []
    for s in seqs:
        pool = {
            "own": [t for t in train if t.genre == s.genre],
            "any": train,
            "waltz": [t for t in train if t.genre == "W"],
        }[which]
        if not pool:
            raise LivedanceError(
                f"{s.name}: no training dance of its genre ({s.genre}) to stand in"
            )
        out.append(excerpt(pool[int(rng.integers(len(pool)))].poses, len(s), rng))
    return out


def window_genres(probs: np.ndarray, n_windows: int, fps: float) -> np.ndarray:
    """(n_windows,) the genre index the estimator's per-frame ``probs`` (T, G) name on most of
    each kinetic window's frames (``metrics.kinetic_features``' windows)."""
    named = probs.argmax(1)
    size, hop = int(round(WINDOW_S * fps)), int(round(HOP_S * fps))
    out = np.empty(n_windows, np.int64)
    for w in range(n_windows):
        counts = np.bincount(named[w * hop : w * hop + size], minlength=probs.shape[1])
        out[w] = int(np.argmax(counts))
    return out


def spread(v) -> str:
    v = np.asarray(v, np.float64)
    return f"{v.mean():.2f}x ({v.min():.2f}-{v.max():.2f}x)"


STAND_INS = ("own", "any", "waltz")  # stand_ins' kinds, measurement 1's columns


def stand_in_means(seqs: list, train: list, which: str, reference, draws: int) -> list:
    """``draws`` seeded draws of ``stand_ins`` for ``seqs``, each as its ``song_means``."""
    rng = np.random.default_rng(0)
    kin = [[metrics.kinetic_features(p, reference.fps) for p in stand_ins(seqs, train, which, rng)]
           for _ in range(draws)]  # fmt: skip
    return [song_means(k, reference) for k in kin]


def measure_stand_ins(splits: dict, means: dict, reference) -> list[str]:
    """Measurement 1's table: for each split's songs (``splits``: name -> songs), the songs'
    difference of each kind of stand-in (``means[name, kind]``: ``stand_in_means``') over the
    real dances' (``harness.song_diversity``'s figure, of the same means)."""
    draws = len(next(iter(means.values())))
    lines = ["1. real motion standing in for each held-out song's dance "
             f"({draws} draws): the songs' difference over the real dances'", "",
             "| split | own genre | any genre | a waltz |", "|---|---|---|---|"]  # fmt: skip
    for part, seqs in splits.items():
        real_means = song_means([metrics.kinetic_features(s.poses, reference.fps) for s in seqs],
                                reference)  # fmt: skip
        real = metrics.diversity(real_means)
        cells = []
        for which in STAND_INS:
            got = [metrics.diversity(m) / real for m in means[part, which]]
            cells.append(f"{spread(got)}; at least 1x on {sum(g >= 1 for g in got)}")
        lines.append(f"| {part} ({len(seqs)} songs) | " + " | ".join(cells) + " |")
    return lines


def measure_pairs(test: list, reference, real_k: list, gen_k: dict, own_means: list,
                  title: str) -> list[str]:  # fmt: skip
    """Measurement 2's table: each class of the test songs' pairs, the checkpoint's dances
    (``gen_k``: seed -> each song's kinetic windows) and the own-genre stand-ins (``own_means``:
    ``stand_in_means``') against the real dances (``real_k``)."""
    genres = [s.genre for s in test]
    real = pair_distances(song_means(real_k, reference))
    gen = [pair_distances(song_means(ks, reference)) for ks in gen_k.values()]
    own = [pair_distances(m) for m in own_means]
    lines = [
        title,
        "",
        "| pairs | the checkpoint's dances | own-genre stand-ins |",
        "|---|---|---|",
    ]
    every = float(np.mean(list(real.values())))
    for name, code in (("all", None),) + PAIRS:
        if code is None:
            cells = [[float(np.mean(list(d.values())) / every) for d in x] for x in (gen, own)]
        else:
            cells = [[class_ratio(d, real, genres, code) for d in x] for x in (gen, own)]
        lines.append(f"| {name} | {spread(cells[0])} | {spread(cells[1])} |")
    return lines


def measure_heard(dancer, test: list, train: list, reference, real_k: list, gen_k: dict,
                  title: str) -> list[str]:  # fmt: skip
    """Measurement 3's table: each test song that is not a waltz, its windows heard as its genre
    and as another, the real and the generated dances' distance from the real test waltzes."""
    codes = list(dancer.genres)
    fps = reference.fps
    wmeans = song_means([k for k, s in zip(real_k, test) if s.genre == "W"], reference)

    def to_waltzes(windows: np.ndarray) -> float:
        return float(np.mean(np.linalg.norm(wmeans - song_means([windows], reference)[0], axis=1)))

    lines = [title, "", "| song | windows | the real dance | the checkpoint's dances | the "
             "training dances of its genre, whole |", "|---|---|---|---|---|"]  # fmt: skip
    for i, s in enumerate(test):
        if s.genre == "W" or s.genre not in codes:
            continue
        named = window_genres(dancer.music_genre(s.features), len(real_k[i]), fps)
        whole = [to_waltzes(metrics.kinetic_features(t.poses, fps)) for t in train
                 if t.genre == s.genre]  # fmt: skip
        right = named == codes.index(s.genre)
        for label, pick in (("heard as its genre", right), ("heard as another", ~right)):
            if not pick.any():
                continue
            ours = [to_waltzes(ks[i][pick[: len(ks[i])]]) for ks in gen_k.values()]
            lines.append(
                f"| {s.name} | {label}: {int(pick.sum())} of {len(pick)} | "
                f"{to_waltzes(real_k[i][pick]):.2f} | {np.mean(ours):.2f} ({min(ours):.2f}-"
                f"{max(ours):.2f}) | {np.mean(whole):.2f} ({min(whole):.2f}-{max(whole):.2f}) |"
            )
    return lines


def measure_fixed(dancer: Dancer, generate, test: list, held: list, train: list, reference,
                  real_k: list, seeds: int, title: str) -> list[str]:  # fmt: skip
    """Measurement 4's table: the dance with the estimator's reading (``generate``, the
    dancer's ``sampled.memo_generate``, whose dances the other measurements made already) and
    with each song's own genre set by hand (``Dancer.fixed_genre``)."""
    fps, names = reference.fps, dancer.feature_config.names
    clf = G.fit([t.poses for t in train], [t.genre for t in train], reference.skeleton, fps)
    genres = [s.genre for s in test]
    real_rows = ev.evaluate_dances([s.poses for s in test], test, reference, names)
    real_pairs = pair_distances(song_means(real_k, reference))

    def dance(k: int, fixed: bool, *songs) -> np.ndarray:
        """``songs`` danced as one stream from a fresh one with seed ``k``, each with its own
        genre set from its first frame where ``fixed`` (a performer's ``--genre``, then
        ``/livedance/control/genre`` at the change)."""
        if not fixed:  # the estimator's reading: the dance generate made, or makes once
            return generate(np.concatenate([s.features for s in songs]), k)
        dancer.reset(k)
        out = []
        try:
            for s in songs:
                dancer.fixed_genre = s.genre if fixed and s.genre in dancer.genres else None
                out.append(dancer.run(s.features)[0])
        finally:
            dancer.fixed_genre = None
        return np.concatenate(out)

    lines = [title, "", "| the genre | songs differ (at least 1x) | rumba to the waltzes | cha-cha "
             "to the others | every song's genre (seeds) | FID_k | switches of "
             f"{len(G.switch_pairs(test))} within 10 s |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for label, fixed in (
        ("the estimator's reading", False),
        ("each song's own, set by hand", True),
    ):
        div, rumba, chacha, every, fid, switches = [], [], [], 0, [], []
        for k in range(seeds):
            dances = [dance(k, fixed, s) for s in test]
            row = ev.evaluate_dances(dances, test, reference, names)
            div.append(row["diversity"] / real_rows["diversity"])
            fid.append(row["FID_k"] / real_rows["FID_k"])
            pairs = pair_distances(
                song_means([metrics.kinetic_features(d, fps) for d in dances], reference)
            )
            rumba.append(class_ratio(pairs, real_pairs, genres, "RW"))
            chacha.append(class_ratio(pairs, real_pairs, genres, "C*"))
            more = [dance(k, fixed, s) for s in held[len(test) :]]
            labels = G.classify_dances(clf, dances + more)
            every += all(a == s.genre for a, s in zip(labels, held) if s.genre != "T")
            delays = G.chain_delays(clf, test, lambda a, b, k=k, f=fixed: dance(k, f, a, b), fps)
            switches.append(sum(d <= 10 for d in delays))
        lines.append(f"| {label} | {spread(div)}; {sum(d >= 1 for d in div)} of {seeds} | "
                     f"{spread(rumba)} | {spread(chacha)} | {every} of {seeds} | {spread(fid)} | "
                     f"{np.mean(switches):.1f} ({min(switches)}-{max(switches)}) |")  # fmt: skip
    return lines


def study(model: str, data: str, seeds: int, draws: int) -> None:
    started = time.perf_counter()
    dancer = load_dancer(model)
    if not dancer.samples:
        raise LivedanceError(f"{model}: not a sampling model (its dance has no seeds)")
    split, test = ev.load_split(data, "test")
    test, train = list(test), list(split.train)
    fps = train[0].fps
    reference = ev.build_reference(train, train[0].skeleton, fps)
    splits = {"test": test, "validation": list(split.val)}
    means = {(part, which): stand_in_means(seqs, train, which, reference, draws)
             for part, seqs in splits.items() for which in STAND_INS}  # fmt: skip
    print("\n".join(measure_stand_ins(splits, means, reference)))
    real_k = [metrics.kinetic_features(s.poses, fps) for s in test]
    generate = memo_generate(dancer)  # each song's dance at each seed, made once
    gen_k = {k: [metrics.kinetic_features(generate(s.features, k), fps) for s in test]
             for k in range(seeds)}  # fmt: skip
    print()
    print("\n".join(measure_pairs(test, reference, real_k, gen_k, means["test", "own"], (
        f"2. the test songs' pairs: their mean distance over the real dances' ({model}, seeds "
        f"0-{seeds - 1}; the own-genre stand-ins, {draws} draws)"))))  # fmt: skip
    print()
    print("\n".join(measure_heard(dancer, test, train, reference, real_k, gen_k, (
        "3. the test songs that are not waltzes, by what the music genre estimator hears over "
        "each 4-s window: distance from the real test waltzes (standardised kinetic features), "
        f"the checkpoint's dances over seeds 0-{seeds - 1}"))))  # fmt: skip
    print()
    held = test + list(split.val)
    print("\n".join(measure_fixed(dancer, generate, test, held, train, reference, real_k, seeds, (
        "4. the held-out songs danced with their own genre set by hand (Dancer.fixed_genre, "
        f"--genre: an estimator never wrong), seeds 0-{seeds - 1}; every song's genre of the "
        f"{len(test) + len(split.val)} held-out songs, the tango not a target"))))  # fmt: skip
    print(f"\n{(time.perf_counter() - started) / 60:.1f} min")


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="models/difference_ceiling.py", description=__doc__.split("\n")[0])
    p.add_argument("model", nargs="?", default=str(MODEL), help="a sampling checkpoint "
                   "(default: the shipped model)")  # fmt: skip
    p.add_argument("--seeds", type=int, default=SEEDS, help=f"seeds of the dance (default {SEEDS})")
    p.add_argument("--draws", type=int, default=DRAWS,
                   help=f"draws of the stand-ins (default {DRAWS})")  # fmt: skip
    p.add_argument("--data", default=str(DATA))
    args = p.parse_args(argv)
    for flag in ("seeds", "draws"):
        if getattr(args, flag) < 1:
            p.error(f"--{flag} {getattr(args, flag)}: give at least 1")
    return run_study(lambda: study(args.model, args.data, args.seeds, args.draws))


if __name__ == "__main__":
    sys.exit(main())
