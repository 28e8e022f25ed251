"""``livedance eval``: every metric for a model and its controls, plots, Table 2, human kit.

A model is judged next to four controls on the same songs, so that a number means something:

- ``ground truth``: the real dance of the song (the ceiling);
- ``static mean pose``: the train split's mean pose, held still (no motion at all);
- ``other song's dance``: the real dance of another song of the split (dancing, but not to this
  music);
- ``model, wrong song``: the model driven by another song's music.

A model that follows the music should beat ``model, wrong song`` on beat alignment and on
scoreRatio. Distribution distances (FID_k, FID_g) compare with the train split's real dances.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from livedance.errors import DataError, OutputError
from livedance.eval import metrics
from livedance.eval.report import (
    FIELD_COLUMNS,
    GROUND_TRUTH,
    METHODS,
    MODEL,
    OTHER_DANCE,
    SIM_KEYS,
    STATIC,
    WRONG_SONG,
    markdown_table,
    music_checks,
    write_json,
)
from livedance.skeleton import Skeleton


@dataclass
class Reference:
    """What generated dances are compared with: the train split's real dances."""

    mean_pose: np.ndarray  # (J, D)
    kinetic: np.ndarray  # (n_windows, Fk)
    geometric: np.ndarray  # (n_windows, Fg)
    skeleton: Skeleton
    fps: float


def build_reference(train: Sequence, skeleton: Skeleton, fps: float) -> Reference:
    """Mean pose and windowed kinetic / geometric features of real dances (``Sequence`` list)."""
    if not train:
        raise DataError("no reference sequences to compare generated dances with")
    poses = [np.asarray(s.poses, np.float64) for s in train]
    mean_pose = np.concatenate(poses).mean(0)
    kin = np.concatenate([metrics.kinetic_features(p, fps) for p in poses])
    geo = np.concatenate([metrics.geometric_features(p, skeleton, fps) for p in poses])
    return Reference(mean_pose, kin, geo, skeleton, fps)


def other_index(i: int, n: int) -> int:
    """The sequence used as 'another song' for sequence ``i`` of ``n``: the next one."""
    return (i + 1) % n if n > 1 else i


def control_dances(
    seqs: Sequence, reference: Reference, generate: Callable[[np.ndarray], np.ndarray] | None
) -> dict[str, list[np.ndarray]]:
    """One dance per sequence for every method; the model methods need ``generate``.

    Args:
        seqs: the evaluated sequences (``livedance.data.Sequence``).
        reference: train-split reference (its mean pose is the static control).
        generate: raw features (T, F) -> joints (T, J, D), e.g. ``lambda f: dancer.generate(f)[0]``.
    """
    n = len(seqs)
    out: dict[str, list[np.ndarray]] = {GROUND_TRUTH: [], STATIC: [], OTHER_DANCE: []}
    if generate is not None:
        out[MODEL] = []
        out[WRONG_SONG] = []
    for i, s in enumerate(seqs):
        other = seqs[other_index(i, n)]
        out[GROUND_TRUTH].append(np.asarray(s.poses))
        out[STATIC].append(np.repeat(reference.mean_pose[None], len(s.poses), axis=0))
        out[OTHER_DANCE].append(np.asarray(other.poses))
        if generate is not None:
            out[MODEL].append(generate(s.features))
            out[WRONG_SONG].append(generate(other.features))
    return {m: out[m] for m in METHODS if m in out}


def beat_index(feature_names: Sequence[str]) -> int:
    try:
        return list(feature_names).index("beat")
    except ValueError:
        raise DataError("the music features have no 'beat' dimension for beat alignment") from None


def evaluate_dances(
    dances: Sequence[np.ndarray],
    seqs: Sequence,
    reference: Reference,
    feature_names: Sequence[str],
    scorer=None,
) -> dict[str, float]:
    """Every metric of one method: ``dances[i]`` danced to the music of ``seqs[i]``.

    Dances and songs of different lengths are compared over their common frames.
    """
    fps = reference.fps
    sk = reference.skeleton
    beat = beat_index(feature_names)
    truths = [np.asarray(s.poses) for s in seqs]
    row: dict[str, float] = {}
    table = metrics.score_table(list(dances), truths)
    for key in SIM_KEYS:
        row[f"cosA {key}"] = table[key].cos_a
        row[f"cosB {key}"] = table[key].cos_b
        row[f"ratio {key}"] = table[key].ratio
    bas, speed, freeze, bone, jit, learned = [], [], [], [], [], []
    for d, s, t in zip(dances, seqs, truths):
        n = min(len(d), len(s.features))
        bas.append(
            metrics.beat_alignment(
                metrics.music_beats(s.features[:n], beat), metrics.motion_beats(d[:n], fps), fps
            )
        )
        speed.append(float(metrics.joint_speed(d, fps).mean()))
        freeze.append(metrics.freeze_fraction(d, fps))
        bone.append(metrics.bone_length_error(d, t, sk))
        jit.append(metrics.jitter(d, fps))
        if scorer is not None:
            from livedance.eval.scoring import score_dance

            learned.append(score_dance(scorer, s.features[:n], d[:n]))
    row["beat align"] = float(np.nanmean(bas))
    kin = [metrics.kinetic_features(d, fps) for d in dances]
    geo = [metrics.geometric_features(d, sk, fps) for d in dances]
    kin_all = np.concatenate(kin)
    geo_all = np.concatenate(geo)
    ref_k, gen_k = metrics.normalise_like(reference.kinetic, kin_all)
    ref_g, gen_g = metrics.normalise_like(reference.geometric, geo_all)
    enough = len(gen_k) >= 2 and len(ref_k) >= 2  # a Gaussian needs two windows
    row["FID_k"] = metrics.frechet_distance(gen_k, ref_k) if enough else float("nan")
    row["FID_g"] = metrics.frechet_distance(gen_g, ref_g) if enough else float("nan")
    row["diversity"] = song_diversity(kin, reference)
    row["speed m/s"] = float(np.mean(speed))
    row["freeze"] = float(np.mean(freeze))
    row["bone err"] = float(np.mean(bone))
    row["jerk m/s3"] = float(np.mean(jit))
    if learned:
        row["learned score"] = float(np.mean(learned))
    return row


def song_diversity(kinetic: Sequence[np.ndarray], reference: Reference) -> float:
    """How much different songs' dances differ: the mean distance between the dances' mean
    kinetic features (``kinetic[i]``: the windows of dance i, ``metrics.kinetic_features``),
    standardised by the train split's kinetic windows."""
    per_seq = metrics.normalise_like(
        reference.kinetic, *[k.mean(0, keepdims=True) for k in kinetic]
    )
    return metrics.diversity(np.concatenate(per_seq[1:]))


def evaluate_methods(
    seqs: Sequence,
    reference: Reference,
    feature_names: Sequence[str],
    generate: Callable[[np.ndarray], np.ndarray] | None = None,
    scorer=None,
) -> tuple[dict[str, dict[str, float]], dict[str, list[np.ndarray]]]:
    """Metrics of the model (if ``generate``) and every control; also returns the dances."""
    if not seqs:
        raise DataError("no sequences to evaluate")
    dances = control_dances(seqs, reference, generate)
    rows = {
        m: evaluate_dances(d, seqs, reference, feature_names, scorer) for m, d in dances.items()
    }
    return rows, dances


def seed_distance(
    generate_seeded: Callable[[np.ndarray, int], np.ndarray],
    seqs: Sequence,
    reference: Reference,
    seeds: tuple[int, int] = (0, 1),
) -> float:
    """Mean distance between the mean kinetic features of one song danced with two seeds.

    Standardised like ``diversity`` (the train split's kinetic windows), so it reads on the same
    scale as the distance between the dances of different songs; 0 for a deterministic model.
    """
    fps = reference.fps
    dists = []
    for s in seqs:
        a, b = (metrics.kinetic_features(generate_seeded(s.features, k), fps) for k in seeds)
        if not len(a) or not len(b):
            continue
        na, nb = metrics.normalise_like(reference.kinetic, a.mean(0, keepdims=True),
                                        b.mean(0, keepdims=True))[1:]  # fmt: skip
        dists.append(float(np.linalg.norm(na - nb)))
    return float(np.mean(dists)) if dists else float("nan")


def sampling_lines(rows: dict[str, dict[str, float]], seed_dist: float | None) -> list[str]:
    """The model's speed and jerk against the real dances', and the two-seed distance."""
    m, t = rows.get(MODEL), rows[GROUND_TRUTH]
    if m is None:
        return []
    lines = [
        f"- mean joint speed {m['speed m/s'] / t['speed m/s']:.2f}x the real dances' "
        f"(target 0.85-1.15x), jerk {m['jerk m/s3'] / t['jerk m/s3']:.2f}x (target 0.5-2x), "
        f"FID_k {m['FID_k'] / t['FID_k']:.1f}x theirs (target at most 3x)"
    ]
    if seed_dist is not None:
        lines.append(
            f"- the same song with seeds 0 and 1: kinetic distance {seed_dist:.2f} "
            f"(between different songs' dances: generated {m['diversity']:.2f}, "
            f"real {t['diversity']:.2f})"
        )
    return lines


def load_split(data: str, part: str, split_seed: int = 0):
    from livedance.data import load_dataset, split_sequences

    seqs = load_dataset(data)
    split = split_sequences(seqs, seed=split_seed)
    chosen = getattr(split, part)
    if not chosen:
        raise DataError(f"{data}: the {part} split is empty")
    return split, chosen


def clip_sequence(seq, seconds: float):
    """The first ``seconds`` of a ``livedance.data.Sequence`` (all of it if shorter)."""
    import dataclasses

    n = int(round(seconds * seq.fps))
    if n >= len(seq):
        return seq
    return dataclasses.replace(
        seq,
        features=seq.features[:n],
        poses=seq.poses[:n],
        mask=seq.mask[:n],
        root=None if seq.root is None else seq.root[:n],
    )


def run_eval(args: argparse.Namespace) -> int:
    """Evaluate one model on one split: table on stdout, metrics.json and PNGs under --out."""
    from livedance.eval.plots import write_figures
    from livedance.model.dancer import load_dancer

    dancer = load_dancer(args.model)
    split, seqs = load_split(args.data, args.split, args.split_seed)
    if args.clip:
        seqs = [clip_sequence(s, args.clip) for s in seqs]
    which = next((i for i, s in enumerate(seqs) if s.name == args.seq), None) if args.seq else 0
    if which is None:
        known = ", ".join(s.name for s in seqs)
        raise DataError(f"--seq {args.seq} is not in the {args.split} split ({known})")
    sk = seqs[0].skeleton
    if sk.name != dancer.skeleton.name:
        raise DataError(
            f"{args.data} has skeleton {sk.name} but the model dances {dancer.skeleton.name}"
        )
    reference = build_reference(split.train, sk, seqs[0].fps)
    temperature, seed = getattr(args, "temperature", 1.0), getattr(args, "seed", 0)
    dancer.temperature = temperature

    def generate(f: np.ndarray, k: int = seed) -> np.ndarray:
        return dancer.generate(f, seed=k)[0]

    rows, dances = evaluate_methods(seqs, reference, dancer.feature_config.names, generate)
    what = f", temperature {temperature:g}, seed {seed}" if dancer.samples else ""
    print(f"{args.model} on the {args.split} split of {args.data} ({len(seqs)} sequences{what})")
    print(markdown_table(rows, FIELD_COLUMNS))
    for line in music_checks(rows):
        print(line)
    seed_dist = (
        seed_distance(generate, seqs, reference, (seed, seed + 1)) if dancer.samples else None
    )
    extra: dict = {"seed_distance": seed_dist}
    for line in sampling_lines(rows, seed_dist):
        print(line)
    if not getattr(args, "no_genre", False):
        from livedance.eval.genre import genre_lines, genre_report

        held = list(split.test) + list(split.val)
        if args.clip:
            held = [clip_sequence(s, args.clip) for s in held]
        extra["genre"] = genre_report(split.train, held, generate)
        for line in genre_lines(extra["genre"]):
            print(line)
    if args.out:
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputError(f"cannot create output directory {out}: {err}") from None
        write_json(
            out / "metrics.json",
            {
                "model": str(args.model),
                "split": args.split,
                "sequences": [s.name for s in seqs],
                "temperature": temperature,
                "seed": seed,
                "rows": rows,
                **extra,
            },
        )
        paths = write_figures(
            out,
            seqs[which],
            dances[MODEL][which],
            reference,
            dancer.feature_config.names,
            label=dancer.arch,
        )
        print(f"wrote {out / 'metrics.json'} and {len(paths)} figures in {out}")
    return 0
