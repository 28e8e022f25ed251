"""``livedance eval --results docs/results.md``: the paper's Table 2 on our data, regenerated.

Trains the five architectures (``configs/ARCH.toml``) and the lookback study of LSTM-SA (5, 15,
30) on the same split with a short, fixed time budget per model (``--minutes``; this must fit a
2-core machine), trains the learned scoring model, evaluates every model and the controls on the
train and test splits and writes a markdown report with figures. Checkpoints that already exist
under ``--models-dir`` are reused unless ``--retrain``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from livedance.atomic import atomic_path
from livedance.errors import LivedanceError, OutputError
from livedance.eval import harness as ev
from livedance.eval import report
from livedance.model.dancer import load_dancer

ARCH_ORDER: tuple[str, ...] = ("lstm-sa", "lstm", "am", "cnn", "sa")  # the paper's ranking
LOOKBACKS: tuple[int, ...] = (5, 15, 30)
PAPER_LOOKBACK = 15
SCORER_FILE = "scorer.pt"


@dataclasses.dataclass(frozen=True)
class Job:
    """One model of the study."""

    arch: str
    lookback: int

    @property
    def name(self) -> str:
        return (
            self.arch
            if self.lookback == PAPER_LOOKBACK
            else f"{self.arch} lookback {self.lookback}"
        )

    @property
    def file(self) -> str:
        return f"{self.arch}-lb{self.lookback}.pt"


def study_jobs() -> list[Job]:
    jobs = [Job(a, PAPER_LOOKBACK) for a in ARCH_ORDER]
    jobs += [Job("lstm-sa", lb) for lb in LOOKBACKS if lb != PAPER_LOOKBACK]
    return jobs


def budget_config(arch: str, lookback: int, minutes: float, configs: Path = Path("configs")):
    """The model helper's ``configs/ARCH.toml`` with the lookback and a time budget instead of
    early stopping: short epochs (20 steps) so the best validation checkpoint is kept often."""
    from livedance.train.config import RunConfig, TrainConfig, load_config

    path = configs / f"{arch}.toml"
    run = load_config(path) if path.is_file() else RunConfig(model={"arch": arch})
    run.model = {**run.model, "arch": arch, "lookback": lookback}
    train = run.train.to_dict()
    train.update(
        max_minutes=float(minutes),
        epochs=10_000,
        patience=10_000,
        threads=1,
        chunks_per_epoch=20 * train["batch_size"],
    )
    run.train = TrainConfig(**train)
    return run


def _train_job(args: tuple[str, Job, float, str]) -> tuple[str, float]:
    data, job, minutes, out = args
    import torch

    from livedance.train.loop import run_training

    torch.set_num_threads(1)
    start = time.perf_counter()
    run_training(
        data, job.arch, budget_config(job.arch, job.lookback, minutes), Path(out), progress=False
    )
    return out, time.perf_counter() - start


def train_study(
    data: str, models_dir: Path, minutes: float, jobs: int, retrain: bool, log=print
) -> dict[str, Path]:
    """Train every job whose checkpoint is missing (``jobs`` at a time); returns name -> path."""
    try:
        models_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create {models_dir}: {err}") from None
    paths = {j.name: models_dir / j.file for j in study_jobs()}
    todo = [
        (data, j, minutes, str(paths[j.name]))
        for j in study_jobs()
        if retrain or not paths[j.name].is_file()
    ]
    if todo:
        log(f"training {len(todo)} models, {minutes:g} min each, {jobs} at a time")
        with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
            for out, secs in pool.map(_train_job, todo):
                log(f"trained {out} in {secs / 60:.1f} min")
    return paths


def train_study_scorer(
    split, path: Path, epochs: int, retrain: bool, log=print, minutes: float = 0.0
):
    """Train (or reuse) the learned scoring model on the train split; returns it."""
    from livedance.eval import scoring

    if path.is_file() and not retrain:
        return scoring.load_scorer(path)
    data = [(s.features, s.poses) for s in split.train]
    config = scoring.ScorerConfig(epochs=epochs, max_minutes=minutes)
    start = time.perf_counter()
    model = scoring.train_scorer(data, config, log=log)
    log(f"trained the scoring model in {(time.perf_counter() - start) / 60:.1f} min")
    scoring.save_scorer(path, model)
    return model


FULL_BUDGET = "lstm-sa (full budget)"
PAPER_ORDER_TEXT = "LSTM-SA > LSTM > AM > CNN > SA"
TABLE2_KEYS: tuple[str, ...] = report.SIM_KEYS  # M2, M1, a=0.5, a=0.7, a=0.9


@dataclasses.dataclass
class ModelResult:
    """Everything the report says about one trained model."""

    name: str
    path: Path
    training: dict
    metrics: dict
    rows: dict[str, dict[str, dict[str, float]]]  # split -> method (model / wrong song) -> row
    dances: dict[str, list[np.ndarray]]  # split -> generated dances


def evaluate_study_model(
    name: str,
    path: Path,
    splits: dict,
    reference,
    names,
    scorer,
) -> ModelResult:
    """Generate on every split and evaluate the model and its wrong-song control."""
    dancer = load_dancer(path)
    ckpt = dancer.checkpoint
    rows, dances = {}, {}
    for part, seqs in splits.items():
        gen = [dancer.generate(s.features)[0] for s in seqs]
        wrong = [gen[ev.other_index(i, len(seqs))] for i in range(len(seqs))]
        rows[part] = {
            report.MODEL: ev.evaluate_dances(gen, seqs, reference, names, scorer),
            report.WRONG_SONG: ev.evaluate_dances(wrong, seqs, reference, names, scorer),
        }
        dances[part] = gen
    return ModelResult(name, path, ckpt.training, ckpt.metrics, rows, dances)


def _evaluate_job(args) -> ModelResult:
    import torch

    torch.set_num_threads(1)
    name, path, splits, reference, names, scorer = args
    print(f"evaluating {name} ({path})", flush=True)
    return evaluate_study_model(name, path, splits, reference, names, scorer)


def beat_sanity(seqs, names, sigmas=(0.05, 0.1, 0.2)) -> dict[str, dict[str, float]]:
    """Beat alignment of real dances with their own song and with the next song's music."""
    from livedance.eval import metrics

    beat = ev.beat_index(names)
    rows: dict[str, dict[str, float]] = {"real dance, own song": {}, "real dance, next song": {}}
    for sigma in sigmas:
        own, other = [], []
        for i, s in enumerate(seqs):
            o = seqs[ev.other_index(i, len(seqs))]
            motion = metrics.motion_beats(s.poses, s.fps)
            own.append(
                metrics.beat_alignment(metrics.music_beats(s.features, beat), motion, s.fps, sigma)
            )
            n = min(len(o.features), len(s.poses))
            other.append(
                metrics.beat_alignment(
                    metrics.music_beats(o.features[:n], beat), motion[motion < n], s.fps, sigma
                )
            )
        col = f"sigma {sigma * 1000:.0f} ms"
        rows["real dance, own song"][col] = float(np.nanmean(own))
        rows["real dance, next song"][col] = float(np.nanmean(other))
    return rows


def learned_range(controls: dict, results: dict) -> float:
    """Spread of the learned score over the test-split controls and models."""
    vals = [r["learned score"] for r in controls.values() if "learned score" in r]
    vals += [r.rows["test"][report.MODEL].get("learned score", np.nan) for r in results.values()]
    vals = [v for v in vals if not np.isnan(v)]
    return float(max(vals) - min(vals)) if vals else float("nan")


def health_verdict(row: dict[str, float], truth: dict[str, float]) -> str:
    """One sentence on freezing / exploding / jitter against the real dances' numbers."""
    speed, ref = row["speed m/s"], truth["speed m/s"]
    notes = []
    if row["freeze"] > 0.5:
        notes.append(f"freezes ({row['freeze']:.0%} of frames below 5 cm/s)")
    if speed > 3 * ref:
        notes.append(
            f"explodes (mean joint speed {report.fmt(speed)} m/s vs {report.fmt(ref)} real)"
        )
    elif speed < ref / 3:
        notes.append(f"moves too little ({report.fmt(speed)} m/s vs {report.fmt(ref)} real)")
    if row["bone err"] > 3 * truth["bone err"]:
        notes.append(f"bones off by {row['bone err']:.0%} (real dances {truth['bone err']:.0%})")
    if row["jerk m/s3"] > 3 * truth["jerk m/s3"]:
        notes.append(
            f"jittery (jerk {report.fmt(row['jerk m/s3'])} vs {report.fmt(truth['jerk m/s3'])})"
        )
    return (
        "; ".join(notes) if notes else "speed, bone lengths and jerk within 3x of the real dances"
    )


def order_sentence(results: dict[str, ModelResult], key: str, part: str) -> tuple[str, float]:
    """Our ordering of the five architectures by scoreRatio ``key`` and Kendall tau vs paper."""
    from livedance.eval import metrics

    archs = [a for a in ARCH_ORDER if a in results]
    vals = {a: results[a].rows[part][report.MODEL][f"ratio {key}"] for a in archs}
    ours = sorted(archs, key=lambda a: -vals[a])
    paper_rank = np.arange(len(archs), 0, -1, dtype=float)
    tau = metrics.kendall_tau(np.array([vals[a] for a in archs]), paper_rank)
    text = " > ".join(f"{a.upper()} ({report.fmt(vals[a])})" for a in ours)
    return text, tau


def _table2(results: dict[str, ModelResult], names: list[str]) -> str:
    cols = [f"{k} {p}" for k in TABLE2_KEYS for p in ("train", "test")]
    rows = {}
    for n in names:
        r = results[n].rows
        rows[n] = {
            f"{k} {p}": r[p][report.MODEL][f"ratio {k}"]
            for k in TABLE2_KEYS
            for p in ("train", "test")
        }
    return report.markdown_table(rows, cols, first="model (scoreRatio)")


def _cos_table(
    results: dict[str, ModelResult],
    names: list[str],
    part: str,
    controls: dict[str, dict[str, float]],
) -> str:
    cols = [f"{w} {k}" for k in TABLE2_KEYS for w in ("cosA", "cosB")]
    rows = {n: results[n].rows[part][report.MODEL] for n in names}
    rows.update({f"{n}: wrong song": results[n].rows[part][report.WRONG_SONG] for n in names[:1]})
    rows.update(controls)
    return report.markdown_table(rows, cols)


def _training_table(results: dict[str, ModelResult]) -> str:
    lines = [
        "| model | epochs | best epoch | best val loss | minutes | parameters | stopped by |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for n, r in results.items():
        t, m = r.training, r.metrics
        best = m.get("best_val_loss")
        lines.append(
            f"| {n} | {t.get('epochs_run', '?')} | {t.get('best_epoch', '?')} | "
            f"{report.fmt(best) if best is not None else 'n/a'} | "
            f"{t.get('seconds', 0) / 60:.1f} | {t.get('parameters', '?')} | "
            f"{t.get('stopped', '?')} |"
        )
    return "\n".join(lines)


def _scorer_table(quality: dict[str, dict[str, float]]) -> str:
    cols = [
        "spearman",
        "kendall",
        "pairwise_acc",
        "mse",
        "mean@0",
        "mean@50",
        "mean@100",
        "mean@150",
        "mean@200",
        "mean@far",
    ]
    return report.markdown_table(quality, cols, first="pairs of")


def results_command(args: argparse.Namespace) -> int:
    """Train what is missing, evaluate everything, write the markdown report and figures."""
    import platform

    import torch

    from livedance.data import load_dataset, split_sequences
    from livedance.eval import scoring
    from livedance.eval.plots import write_figures
    from livedance.features import FeatureConfig

    out_md = Path(args.results)
    figures = Path(args.figures)
    models_dir = Path(args.models_dir)
    for d in (figures, out_md.parent):
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputError(f"cannot create {d}: {err}") from None
    started = time.perf_counter()
    paths = train_study(args.data, models_dir, args.minutes, args.jobs, args.retrain)
    from livedance.model import DETERMINISTIC_MODEL

    if DETERMINISTIC_MODEL.is_file():  # Table 2 is the paper's deterministic model's
        try:
            load_dancer(DETERMINISTIC_MODEL)
            paths[FULL_BUDGET] = DETERMINISTIC_MODEL
        except LivedanceError as err:
            print(f"leaving out the full-budget model: {err}")
    torch.set_num_threads(max(1, args.jobs))
    train_cfg = budget_config("lstm-sa", PAPER_LOOKBACK, args.minutes).train
    seqs = load_dataset(args.data)
    split = split_sequences(
        seqs, seed=train_cfg.split_seed, val=train_cfg.val_fraction, test=train_cfg.test_fraction
    )
    # Generation costs ~1 s per 250 frames here: the train split is judged on its first
    # --train-seconds of every song, the test split on whole songs.
    splits = {
        "train": [ev.clip_sequence(s, args.train_seconds) for s in split.train],
        "test": split.test,
    }
    sk, fps = split.train[0].skeleton, split.train[0].fps
    names = FeatureConfig().names
    scorer = train_study_scorer(
        split,
        models_dir / SCORER_FILE,
        args.scorer_epochs,
        args.retrain,
        log=print,
        minutes=args.scorer_minutes,
    )
    scorer_quality = scoring.evaluate_scorer(
        scorer,
        [(s.features, s.poses) for s in split.train],
        [(s.features, s.poses) for s in split.test],
    )
    reference = ev.build_reference(split.train, sk, fps)
    sanity = beat_sanity(seqs, names)
    controls = {}
    for part, ss in splits.items():
        dances = ev.control_dances(ss, reference, None)
        controls[part] = {
            m: ev.evaluate_dances(d, ss, reference, names, scorer) for m, d in dances.items()
        }
    results: dict[str, ModelResult] = {}
    todo = [(n, p, splits, reference, names, scorer) for n, p in paths.items()]
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for res in pool.map(_evaluate_job, todo):
            results[res.name] = res
    for name, path in paths.items():
        trained_on = results[name].training.get("sequences", {}).get("test")
        if trained_on is not None and sorted(trained_on) != sorted(s.name for s in split.test):
            if name == FULL_BUDGET:
                print(f"leaving out {path}: it was trained on another split")
                del results[name]
                continue
            raise OutputError(f"{path} was trained on another split; rerun with --retrain")
    main = FULL_BUDGET if FULL_BUDGET in results else "lstm-sa"
    fig_paths = write_figures(
        figures,
        split.test[0],
        results[main].dances["test"][0],
        reference,
        names,
        label=main,
    )
    text = build_report(
        args,
        results,
        controls,
        scorer_quality,
        split,
        fig_paths,
        out_md,
        sanity,
        minutes_total=(time.perf_counter() - started) / 60,
        machine=f"{platform.machine()}, {os.cpu_count()} CPU cores, torch {torch.__version__}",
    )
    from livedance.eval.sampled import END, START

    before = out_md.read_text() if out_md.is_file() else ""
    if START in before and END in before:  # keep the sampling model's section (--sampling-section)
        kept = before[before.index(START) : before.index(END) + len(END)]
        text = text.rstrip("\n") + "\n\n" + kept + "\n"
    with atomic_path(out_md) as tmp:
        tmp.write_text(text)
    report.write_json(
        out_md.with_suffix(".json"),
        {
            "models": {n: {"rows": r.rows, "training": r.training} for n, r in results.items()},
            "controls": controls,
            "scorer": scorer_quality,
            "beat_sanity": sanity,
        },
    )
    print(f"wrote {out_md}, {out_md.with_suffix('.json')} and {len(fig_paths)} figures")
    return 0


def build_report(
    args,
    results,
    controls,
    scorer_quality,
    split,
    fig_paths,
    out_md: Path,
    sanity: dict,
    minutes_total: float,
    machine: str,
) -> str:
    """The markdown text of docs/results.md."""
    archs = [a for a in ARCH_ORDER if a in results]
    lookbacks = [j.name for j in study_jobs() if j.arch == "lstm-sa" and j.name in results]
    lookbacks.sort(key=lambda n: next(j.lookback for j in study_jobs() if j.name == n))
    full_budget = [FULL_BUDGET] if FULL_BUDGET in results else []
    rel = [Path(os.path.relpath(p, out_md.parent)).as_posix() for p in fig_paths]
    L: list[str] = []
    add = L.append
    add("# Results: the paper's Table 2 on Dance-with-Melody, plus the field's metrics\n")
    add("Generated by `make results`, which runs\n")
    add("```\n.venv/bin/livedance eval --results docs/results.md --data ../shared/data/dwm\n```\n")
    add(
        f"(training budget {args.minutes:g} min per model, {args.jobs} models at a time, one torch "
        f"thread each; checkpoints in `{args.models_dir}/`, reused when present, `--retrain` "
        f"to start over). This command took {minutes_total:.0f} min on {machine} (evaluation "
        "plus whatever training it still had to do; the training table gives each model's own "
        "minutes).\n"
    )
    add(
        "**Read every number here as the result of a very short training budget.** The paper "
        "trains for many epochs on a GPU; here each model gets the same few minutes of a shared "
        "2-core CPU, so the ranking of the architectures says as much about how fast each one "
        "learns as about how well it can end up dancing.\n"
    )
    add(
        f"Split (by sequence, stratified by genre, seed 0): {len(split.train)} train, "
        f"{len(split.val)} validation (early stopping), {len(split.test)} test sequences. "
        f"Test: {', '.join(s.name for s in split.test)}.\n"
    )
    add("## Training\n")
    add(_training_table(results) + "\n")
    add("## Table 2: scoreRatio = cosA / cosB\n")
    add(
        "cosA: cosine similarity of a generated dance's metric curve with the real dance of the "
        "same music; cosB: with the real dances of the other songs of the split (mean). M1: mean "
        "distance of the joints to their centroid per frame; M2: per-joint displacement between "
        "frames; a: `a*cos(M1) + (1-a)*cos(M2)`. Above 1 means closer to its own song's dance "
        "than to other songs' dances.\n"
    )
    add(_table2(results, archs + full_budget) + "\n")
    if full_budget:
        add(
            f"'{FULL_BUDGET}' is `models/lstm-sa-dwm23.pt`, the paper's deterministic LSTM-SA "
            "trained with the full budget of `configs/lstm-sa.toml` on the same split (the default "
            "model before the sampling LSTM-SA); it is not part of the ordering below.\n"
        )
    add("Paper's ordering: " + PAPER_ORDER_TEXT + ". Ours (test, by scoreRatio):\n")
    for key in TABLE2_KEYS:
        text, tau = order_sentence(results, key, "test")
        add(f"- {key}: {text}; Kendall tau with the paper's order {report.fmt(tau)}")
    agree = []
    for key in TABLE2_KEYS:
        _, tau = order_sentence(results, key, "test")
        agree.append(tau)
    add("")
    add(
        f"Mean Kendall tau over the five metrics: {report.fmt(float(np.nanmean(agree)))} (1: the "
        "paper's order exactly, 0: unrelated, -1: reversed).\n"
    )
    c = controls["test"]
    add(
        f"How to read these: the static mean pose has cosA M1 = "
        f"{c[report.STATIC]['cosA M1']:.3f}, because M1's curve is positive and nearly constant "
        "for any upright body, so M1 and the mixes with large a put every dance near 1. On M2 "
        f"the real dance scores {c[report.GROUND_TRUTH]['ratio M2']:.3f} and "
        f"another song's real dance {c[report.OTHER_DANCE]['ratio M2']:.3f}. Epochs differ between "
        "models because a training step costs differently per architecture under the same "
        "wall-clock budget (see Training).\n"
    )
    add("### cosA and cosB on the test split, with the controls\n")
    add(_cos_table(results, archs, "test", controls["test"]) + "\n")
    add("## The field's metrics and motion health (test split)\n")
    add(
        "beat align: Bailando/FACT beat alignment score (music beats: aubio tempo, the features' "
        "`beat` dimension; motion beats: local minima of the mean joint speed smoothed over "
        "83 ms; sigma 50 ms). FID_k / FID_g: Frechet distance to the train split's real dances "
        "of 4 s windows of kinetic (per-joint speed, its spread, acceleration, vertical speed) "
        "and geometric features (distances between end points of the skeleton), standardised by "
        "the train split. diversity: mean distance between the dances' mean kinetic features. "
        "speed: mean joint speed; freeze: share of frames under 5 cm/s; bone err: mean relative "
        "bone-length deviation from the real dance; jerk: mean third derivative. learned score: "
        "the scoring model below.\n"
    )
    cols = list(report.FIELD_COLUMNS) + ["learned score"]
    rows = {}
    for n in archs + full_budget + [x for x in lookbacks if x not in archs]:
        rows[n] = results[n].rows["test"][report.MODEL]
        rows[f"{n}, wrong song"] = results[n].rows["test"][report.WRONG_SONG]
    rows.update(controls["test"])
    add(report.markdown_table(rows, cols) + "\n")
    add("### Can beat alignment tell a real dance from a mismatched one here?\n")
    add(
        f"All {len(split.train) + len(split.val) + len(split.test)} real dances, scored against "
        "their own song's beats and against the next song's beats, for three tolerances:\n"
    )
    add(report.markdown_table(sanity, list(next(iter(sanity.values()))), first="dance") + "\n")
    own, nxt = sanity["real dance, own song"], sanity["real dance, next song"]
    gap = max(own[c] - nxt[c] for c in own)
    first = next(iter(own))
    verdict = (
        "on this data (25 fps, beats from aubio) the beat alignment score does not tell a dance "
        "that follows its music from one that does not, so a model's beat alignment here says "
        "little about musicality"
        if gap < 0.02
        else "the score does separate a dance from a mismatched one on this data"
    )
    add(
        f"Against their own song's beats the real dances score {own[first]:.3f} ({first}), "
        f"against another song's {nxt[first]:.3f}; the largest own-minus-other difference over "
        f"the three tolerances is {gap:+.3f}: {verdict}.\n"
    )
    add("### Motion health verdicts\n")
    truth = controls["test"][report.GROUND_TRUTH]
    for n in archs + full_budget + [x for x in lookbacks if x not in archs]:
        add(f"- {n}: " + health_verdict(results[n].rows["test"][report.MODEL], truth))
    add("")
    add("### Does each model follow the music?\n")
    add(
        "A model that follows the music must beat the same model driven by the wrong song "
        "on beat alignment and scoreRatio.\n"
    )
    for n in archs + full_budget + [x for x in lookbacks if x not in archs]:
        checks = report.music_checks(results[n].rows["test"])
        add(f"- {n}: " + "; ".join(checks))
    add("")
    add("## Lookback study (LSTM-SA, test split)\n")
    cols = [*report.FIELD_COLUMNS[: report.FIELD_COLUMNS.index("FID_g") + 1], "learned score"]
    add(
        report.markdown_table(
            {n: results[n].rows["test"][report.MODEL] for n in lookbacks}, cols, first="model"
        )
        + "\n"
    )
    add("## The learned scoring model\n")
    add(
        "Two branches (music: 28 features, dance: 69 joint coordinates) of 3 LSTM layers and a "
        "dense layer, joined by two dense layers; trained on 4 s windows of the train split "
        "misaligned by 0, 50, 100, 150, 200 frames (targets 1.0 ... 0.6) or by 250 frames and "
        "more (0.5). How well it ranks fresh pairs of the train and the held-out test "
        "sequences (mean@k: mean score of pairs k frames apart):\n"
    )
    add(_scorer_table(scorer_quality) + "\n")
    test_q = scorer_quality["test"]
    spread = max(test_q[f"mean@{k}"] for k in (0, 50, 100, 150, 200)) - test_q["mean@far"]
    add(
        f"On held-out pairs its mean scores span {spread:.3f} from aligned to far pairs "
        f"(targets span 0.5) and it orders {test_q['pairwise_acc']:.0%} of differently "
        "labelled pairs correctly (50% is chance). Its 'learned score' column above should be "
        "read with that in mind: it is the same score for the ground truth, the static pose "
        "and the models to within "
        f"{learned_range(controls['test'], results):.3f}.\n"
    )
    fig_model = FULL_BUDGET if full_budget else "lstm-sa"
    add(f"## Figures ({fig_model}, first test sequence, {split.test[0].name})\n")
    for p in rel:
        add(f"![{Path(p).stem}]({p})\n")
    add("## Notes\n")
    add(
        "- Every number above was computed by this command on this data; nothing is copied "
        "from the paper."
    )
    add(
        "- The paper's 2D OpenPose data are replaced by the 3D Dance-with-Melody motion "
        "capture (23 joints, root-relative metres); M1's centre point is the joints' centroid."
    )
    add(
        "- 'other song's dance' and 'model, wrong song' pair song i with sequence i + 1 of "
        "the same split; dances and songs of different length are compared over their common "
        "frames."
    )
    return "\n".join(L) + "\n"
