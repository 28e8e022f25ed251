"""The sampling model's section of ``docs/results.md``: does the dancer dance to the song?

``livedance eval --sampling-section docs/results.md`` (also part of ``make results``) judges the
shipped sampling LSTM-SA next to the deterministic LSTM-SA it replaced, on the test split (songs
never trained on), and writes one section of the report between two markers, leaving the rest of
the file as it is; it needs no retraining. It measures what issue 11 asks for:

- the field's metrics (FID_k, FID_g, speed, jerk, diversity, beat alignment, scoreRatio) at a
  few temperatures, with the real dances and the wrong-song control;
- genre from motion (``livedance.eval.genre``) on the validation and test songs, and the delay
  of a genre switch in one stream of two songs;
- the distance between two seeds' dances of the same song, and how much the validation songs'
  dances differ (a second split of the same make-up as the test split's);
- what the model's music genre estimator hears in each held-out song (the genre it feeds the
  network and the genre prior), and when it names the new genre in each chain of two songs
  (sooner than that, a dance that follows it cannot switch);
- the targets over ``SEEDS`` seeds of the dance (seed 0 is the rest of the section's): each
  target's mean, lowest and highest figure and on how many seeds it is met, since one draw can
  meet a target that the model does not (``seed_figures``);
- two figures: joint speed with the beats, and skeleton frames, for a cha-cha, a rumba and a
  waltz of the test split, generated against real.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np

from livedance.atomic import atomic_path
from livedance.data.dwm import GENRE_NAMES
from livedance.errors import OutputError
from livedance.eval import genre as G
from livedance.eval import harness as ev
from livedance.eval import metrics
from livedance.eval.genre import genre_lines, genre_report
from livedance.eval.plots import plot_beats_by_song, plot_skeletons_by_song
from livedance.eval.report import FIELD_COLUMNS, GROUND_TRUTH, MODEL, WRONG_SONG, markdown_table
from livedance.model.sampling import CONTEXT_WARMUP
from livedance.train.augment import fresh_starts

START = "<!-- sampling-section: start (livedance eval --sampling-section) -->"
END = "<!-- sampling-section: end -->"
TEMPERATURES = (1.0, 2.0, 0.0)
SEEDS = 10  # seeds of the dance (0 .. SEEDS - 1) whose spread the targets table also gives


TARGETS = {  # issue 11's bound on each figure of ``seed_figures`` that has one
    "fid": lambda x: x <= 3,
    "speed": lambda x: 0.85 <= x <= 1.15,
    "jerk": lambda x: 0.5 <= x <= 2,
    "div": lambda x: x >= 1,
    "ratio": lambda x: x >= 1.02,
}


def _figures(row: dict, real: dict, labels: list, held: list, delays: list) -> dict[str, float]:
    """The targets' figures of one seed: its metrics ``row`` on the test songs against the real
    dances' ``real``, its genre ``labels`` of the ``held`` songs, its test chains' ``delays``."""
    return {
        "fid": row["FID_k"] / real["FID_k"],
        "speed": row["speed m/s"] / real["speed m/s"],
        "jerk": row["jerk m/s3"] / real["jerk m/s3"],
        "div": row["diversity"] / real["diversity"],
        "ratio": row["ratio a=0.5"],
        "genre": float(sum(a == s.genre for a, s in zip(labels, held))),
        "every_genre": float(all(a == s.genre for a, s in zip(labels, held) if s.genre != "T")),
        "switches": float(sum(d <= 10 for d in delays)),
        "switch_all": float(bool(delays) and max(delays) <= 10),
    }


def seed_figures(
    generate, clf, test: list, held: list, reference, names, real: dict, labels_out=None
) -> dict[str, float]:
    """The targets' figures of one seed's dances (``generate(features) -> joints``): against
    the real dances' row ``real`` on the test songs, the genre on the ``held`` songs (their
    labels also appended to ``labels_out``), the switches of the test songs' chains."""
    row = ev.evaluate_dances([generate(s.features) for s in test], test, reference, names)
    labels = G.classify_dances(clf, [generate(s.features) for s in held])
    if labels_out is not None:
        labels_out.extend(labels)
    delays = G.chain_delays(clf, test, G.danced_chains(generate), reference.fps)
    return _figures(row, real, labels, held, delays)


def spread(figs: list[dict], key: str, fmt: str, unit: str = "") -> str:
    """The mean, lowest and highest of ``key`` over the seeds' figures, and on how many seeds
    its target (``TARGETS``) is met; empty without figures."""
    if not figs:
        return ""
    v = np.array([f[key] for f in figs])
    lo, hi = format(v.min(), fmt), format(v.max(), fmt)
    out = f"{format(v.mean(), fmt)}{unit} ({lo}-{hi}{unit})"
    met = TARGETS.get(key)
    if met is not None:
        out += f"; met on {sum(bool(met(x)) for x in v)}"
    return out


def _targets(
    m: dict, t: dict, wrong: dict, seed_dist: float, g: dict, val_div: float, figs: list[dict]
) -> list[list[str]]:
    """The targets table's rows: measurement, seed 0's result, the seeds' spread (``figs``:
    ``seed_figures`` of seeds 0, 1, ...), target, met on seed 0."""

    def ok(flag: bool) -> str:
        return "met" if flag else "not met"

    def sp(key: str, fmt: str, unit: str = "") -> str:
        return spread(figs, key, fmt, unit)

    def on(key: str) -> str:
        return f"; met on {int(sum(f[key] for f in figs))}" if figs else ""

    fid = m["FID_k"] / t["FID_k"]
    speed = m["speed m/s"] / t["speed m/s"]
    jerk = m["jerk m/s3"] / t["jerk m/s3"]
    div = m["diversity"] / t["diversity"]
    delays = [s["delay_s"] for s in g["switches"]]
    also = [s["delay_s"] for s in g.get("switches_also", [])]
    held = [(a, b) for a, b in zip(g["generated_labels"], g["truth"]) if b != "T"]
    n_held = len(g["truth"])
    n_chains = len(delays)
    return [
        ["FID_k / real dances' FID_k", f"{fid:.1f}x ({m['FID_k']:.1f} vs {t['FID_k']:.1f})",
         sp("fid", ".1f", "x"), "at most 3x", ok(TARGETS["fid"](fid))],
        ["FID_g", f"{m['FID_g']:.1f} (real {t['FID_g']:.1f})", "", "reported", ""],
        ["mean joint speed / real", f"{speed:.2f}x",
         sp("speed", ".2f", "x"), "0.85x-1.15x", ok(TARGETS["speed"](speed))],
        ["jerk / real", f"{jerk:.2f}x", sp("jerk", ".2f", "x"), "0.5x-2x",
         ok(TARGETS["jerk"](jerk))],
        ["songs differ (diversity / real)", f"{div:.2f}x (the validation songs: {val_div:.2f}x)",
         sp("div", ".2f", "x"), "at least 1x", ok(TARGETS["div"](div))],
        ["the same song, seeds 0 and 1 (kinetic distance)", f"{seed_dist:.2f}", "",
         "two different dances (> 0)", ok(seed_dist > 0)],
        ["scoreRatio a=0.5", f"{m['ratio a=0.5']:.3f} (wrong song {wrong['ratio a=0.5']:.3f})",
         sp("ratio", ".3f"), "at least 1.02", ok(TARGETS["ratio"](m["ratio a=0.5"]))],
        ["beat alignment", f"{m['beat align']:.3f} (wrong song {wrong['beat align']:.3f}, "
         f"real {t['beat align']:.3f})", "", "reported", ""],
        ["genre of generated held-out dances", f"{g['generated_accuracy']:.3f} "
         f"(majority class {g['majority']:.3f})",
         (sp("genre", ".1f") + f" of {n_held} songs" + on("every_genre")) if figs else "",
         "every cha-cha, rumba, waltz; above majority",
         ok(all(a == b for a, b in held) and g["generated_accuracy"] > g["majority"])],
        ["genre switch delay", ", ".join(f"{d:.0f} s" for d in delays)
         + (" (the validation songs: " + ", ".join(f"{d:.0f} s" for d in also) + ")"
            if also else ""),
         (sp("switches", ".1f") + f" of {n_chains} within 10 s" + on("switch_all"))
         if figs else "",
         "within 10 s", ok(bool(delays) and max(delays) <= 10)],
    ]  # fmt: skip


def _diversity_ratio(dances: list, seqs: list, reference, fps: float) -> float:
    """How much the songs' generated dances differ against how much their real dances do."""
    kin = [metrics.kinetic_features(d, fps) for d in dances]
    real = [metrics.kinetic_features(s.poses, fps) for s in seqs]
    return ev.song_diversity(kin, reference) / ev.song_diversity(real, reference)


def _estimator_genres(dancer) -> list[str] | None:
    """The genre codes of the model's music genre estimator's outputs (the training split's,
    sorted), or None for a model without one."""
    codes = (dancer.checkpoint.training or {}).get("genres")
    return codes if dancer.config.genre_input and codes else None


def _heard_most(dancer, features: np.ndarray, n: int) -> tuple[int, float]:
    """The output of the model's music genre estimator (``Dancer.music_genre``, ``n`` genres)
    that it names most over the frames of raw ``features`` after the first ``CONTEXT_WARMUP``
    (its averages warm up; the last frame of a shorter song), and the share of those frames."""
    p = dancer.music_genre(features)
    p = p[CONTEXT_WARMUP:] if len(p) > CONTEXT_WARMUP else p[-1:]
    counts = np.bincount(p.argmax(1), minlength=n)
    k = int(counts.argmax())
    return k, counts[k] / len(p)


def music_genre_lines(dancer, seqs: list) -> list[str]:
    """What the model's music genre estimator hears in each song (``Dancer.music_genre``): the
    genre it names most over the frames after the first ``CONTEXT_WARMUP`` (its averages warm
    up), with the share of those frames; none for a model without one."""
    codes = _estimator_genres(dancer)
    if not codes:
        return []
    heard = []
    for s in seqs:
        k, share = _heard_most(dancer, s.features, len(codes))
        heard.append(f"{s.name} {codes[k]} ({share:.0%})")
    return [
        "- what the model's music genre estimator hears (trained on the train split's songs; "
        "it feeds the network and the genre prior): the genre it names most over each song's "
        "frames after the first 10 s, with their share: " + ", ".join(heard)
    ]


LEVELS_DB = (-12.0, -6.0, 6.0)  # the levels the songs are also heard at (a room's microphone)


def music_level_lines(dancer, seqs: list, clf, generate) -> list[str]:
    """How much of the genre is left when every song of ``seqs`` is heard ``LEVELS_DB`` decibels
    louder or quieter (``FeatureConfig.level_change``; a microphone hears the room's level): the
    songs whose genre the music genre estimator names most (``_heard_most``), and the
    generated dances (``generate``, seed 0) that the motion classifier ``clf`` names right;
    none for a model without an estimator."""
    codes = _estimator_genres(dancer)
    if not codes:
        return []
    change = dancer.feature_config.level_change().astype(np.float32)
    parts = []
    for db in LEVELS_DB:
        heard = danced = 0
        for s in seqs:
            f = s.features + np.float32(db) * change
            heard += codes[_heard_most(dancer, f, len(codes))[0]] == s.genre
            danced += clf.classify(generate(f)) == s.genre
        parts.append(
            f"{db:+.0f} dB: the estimator names {heard} and the dances are {danced} of "
            f"{len(seqs)} songs' genre"
        )
    return [
        "- the songs heard louder or quieter (every song's level moved, as a microphone hears a "
        "room: `FeatureConfig.level_change`; seed 0): " + "; ".join(parts)
    ]


FIRST_SECONDS = (10, 20)  # the first seconds of a song's dance that the motion classifier names
FRESH_EVERY_S = 20.0  # the streams started fresh within each song, this many seconds apart


def first_seconds_lines(dancer, seqs: list, clf, generate) -> list[str]:
    """How a stream's first seconds are danced and heard: the songs of ``seqs`` whose dance's
    (``generate``, seed 0, from a fresh stream) first ``FIRST_SECONDS`` the motion classifier
    ``clf`` names right, against their real dances'; with a music genre estimator, the share of
    the first 1-10 s of streams started fresh every ``FRESH_EVERY_S`` seconds within each song
    (``augment.fresh_starts``: the live extractor started there, as a live session starts) that
    it names right."""
    fps = dancer.fps
    cells = []
    for sec in FIRST_SECONDS:
        n = int(round(sec * fps))
        danced = sum(clf.classify(generate(s.features)[:n]) == s.genre for s in seqs)
        real = sum(clf.classify(s.poses[:n]) == s.genre for s in seqs)
        cells.append(f"the first {sec} s of {danced} (the real dances: {real})")
    lines = [
        "- the first seconds of each song's dance from a fresh stream (seed 0), named in its "
        "genre by the motion classifier: " + ", ".join(cells) + f" of {len(seqs)} songs"
    ]
    codes = _estimator_genres(dancer)
    if not codes:
        return lines
    right = []  # per stream started fresh, the share of its frames named right
    for s in seqs:
        for raw in fresh_starts(s.audio_path, s.audio_start, s.duration, FRESH_EVERY_S,
                                dancer.feature_config):  # fmt: skip
            labels = dancer.music_genre(raw).argmax(1)[int(fps) :]  # from 1 s in
            right.append(float(np.mean([codes[k] == s.genre for k in labels])))
    if right:
        lines.append(
            f"- the music genre estimator on {len(right)} streams started fresh every "
            f"{FRESH_EVERY_S:.0f} s within the songs (through the live extractor, as a live "
            f"session starts there): {np.mean(right):.0%} of their frames from 1 s to 10 s "
            "named right"
        )
    return lines


def music_switch_lines(dancer, groups: list[list]) -> list[str]:
    """When the model's music genre estimator names the second song's genre in each chain of
    two songs of every group (``genre.switch_pairs``, the chains the switch delays are of): the
    switch rule (``genre.follow_delay``) on its reading once a second, from a fresh stream. A
    dance that follows the estimator can follow a switch no sooner; none for a model without
    one."""
    codes = _estimator_genres(dancer)
    if not codes:
        return []
    fps = dancer.fps
    heard = []
    for seqs in groups:
        for i, j in G.switch_pairs(seqs):
            a, b = seqs[i], seqs[j]
            p = dancer.music_genre(np.concatenate([a.features, b.features]))
            frames = np.arange(round(fps) - 1, len(p), round(fps))  # a reading once a second
            labels = [codes[k] for k in p[frames].argmax(1)]
            delay = G.follow_delay((frames + 1) / fps, labels, len(a.features) / fps, b.genre)
            heard.append(f"{a.name} -> {b.name} after {delay:.0f} s")
    return [
        "- when the music genre estimator names the new genre in each chain (the switch rule "
        "on its reading once a second; a dance that follows it can switch no sooner): "
        + ", ".join(heard)
    ]


def memo_generate(dancer):
    """``generate(features, seed=0) -> joints``: the dancer's dance at its temperature (and its
    genre set by hand, ``Dancer.fixed_genre``), made once per song, seed, temperature and genre
    set: a song's own dance is also another's wrong-song dance, and the table's dances are the
    seeds', the diversity's and the genre's."""
    made: dict[tuple[float, str | None, int, bytes], np.ndarray] = {}

    def generate(f: np.ndarray, k: int = 0) -> np.ndarray:
        key = (
            float(dancer.temperature),
            getattr(dancer, "fixed_genre", None),
            k,
            hashlib.sha1(np.ascontiguousarray(f).tobytes()).digest(),
        )
        if key not in made:
            made[key] = dancer.generate(f, seed=k)[0]
        return made[key]

    return generate


def sampling_section(
    data: str,
    model: str | Path,
    baseline: str | Path | None,
    figures: Path,
    *,
    temperatures: tuple[float, ...] = TEMPERATURES,
    seeds: int = SEEDS,
    md_dir: Path = Path("docs"),
    clip: float = 0.0,
    log=print,
) -> str:
    """Evaluate and return the markdown section (figures written under ``figures``); ``clip``
    judges only the first seconds of every song (tests)."""
    from livedance.eval.report import METHODS  # noqa: F401  (the row names used below)
    from livedance.model.dancer import load_dancer

    started = time.perf_counter()
    split, test = ev.load_split(data, "test")
    val = list(split.val)
    if clip:
        test = [ev.clip_sequence(s, clip) for s in test]
        val = [ev.clip_sequence(s, clip) for s in val]
    held = list(test) + val
    sk, fps = split.train[0].skeleton, split.train[0].fps
    reference = ev.build_reference(split.train, sk, fps)
    dancer = load_dancer(model)
    names = dancer.feature_config.names
    rows: dict[str, dict[str, float]] = {}
    dances_t1 = None
    controls = None
    generate = memo_generate(dancer)

    temps = temperatures if dancer.samples else (1.0,)
    for temp in temps:
        dancer.temperature = temp
        log(f"evaluating {model} at temperature {temp:g}")
        r, d = ev.evaluate_methods(test, reference, names, generate)
        label = f"sampling lstm-sa, T={temp:g}" if dancer.samples else "shipped model"
        rows[label] = r[MODEL]
        rows[f"{label}, wrong song"] = r[WRONG_SONG]
        if dances_t1 is None:
            dances_t1, controls, main_label = d, r, label
    dancer.temperature = temps[0]
    if baseline is not None:
        base = load_dancer(baseline)
        log(f"evaluating {baseline}")
        r, _ = ev.evaluate_methods(test, reference, names, lambda f: base.generate(f)[0])
        rows["deterministic lstm-sa (shipped before)"] = r[MODEL]
        rows["deterministic lstm-sa, wrong song"] = r[WRONG_SONG]
    for k in (GROUND_TRUTH, "other song's dance", "static mean pose"):
        rows[k] = controls[k]

    seed_dist = ev.seed_distance(generate, test, reference) if dancer.samples else 0.0
    val_div = _diversity_ratio([generate(s.features) for s in val], val, reference, fps)
    log("genre measurements")
    clf = G.fit([q.poses for q in split.train], [q.genre for q in split.train], sk, fps)
    g = genre_report(split.train, held, generate, loso=not clip, switch_also=val, clf=clf)
    figs = []
    if dancer.samples and seeds:  # seed 0's from the section's own rows, labels and dances
        test_delays = G.chain_delays(clf, list(test), G.danced_chains(generate), fps)
        figs.append(_figures(rows[main_label], rows[GROUND_TRUTH], g["generated_labels"], held,
                             test_delays))  # fmt: skip
    for k in range(1, seeds if dancer.samples else 0):
        log(f"seed {k}")
        figs.append(seed_figures(lambda f, k=k: generate(f, k), clf, list(test), held,
                                 reference, names, rows[GROUND_TRUTH]))  # fmt: skip
    base_g = None
    if baseline is not None:
        base_g = genre_report(
            split.train, held, lambda f: base.generate(f)[0],
            loso=False,
        )  # fmt: skip
    # figures: a cha-cha, a rumba and a waltz of the test split
    picks = []
    for genre_code in ("C", "R", "W"):
        i = next((i for i, s in enumerate(test) if s.genre == genre_code), None)
        if i is not None:
            picks.append(i)
    beat = list(names).index("beat")
    songs = [
        (f"{GENRE_NAMES[test[i].genre]} {test[i].name}", dances_t1[MODEL][i], test[i].poses,
         test[i].features)
        for i in picks
    ]  # fmt: skip
    try:
        figures.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create {figures}: {err}") from None
    f1 = plot_beats_by_song(figures / "genre_beats.png", songs, beat, fps,
                            f"joint speed and beats, {main_label} vs real")  # fmt: skip
    f2 = plot_skeletons_by_song(figures / "genre_skeletons.png", [s[:3] for s in songs], sk, fps,
                                f"skeleton frames (first 4 s), {main_label} vs real")  # fmt: skip
    m, t, wrong = rows[main_label], rows[GROUND_TRUTH], rows[f"{main_label}, wrong song"]
    minutes = (time.perf_counter() - started) / 60
    span = f"seeds 0-{len(figs) - 1}"

    def shown(path: str | Path) -> str:
        p = Path(path).resolve()
        try:
            return p.relative_to(Path.cwd().resolve()).as_posix()
        except ValueError:
            return p.as_posix()

    rel = [Path(p).resolve() for p in (f1, f2)]
    try:
        rel = [p.relative_to(md_dir.resolve()) for p in rel]
    except ValueError:
        pass
    lines = [
        START,
        "## The sampling LSTM-SA: does the dancer dance to the song?",
        "",
        f"Written by `livedance eval --sampling-section` ({minutes:.0f} min; model "
        f"`{shown(model)}`"
        + (f", compared with `{shown(baseline)}`" if baseline else "")
        + "; every dance from seed 0 unless said). Test split: "
        + ", ".join(s.name for s in test)
        + "; genre measurements on the validation and test songs (never trained on).",
        "",
        markdown_table(rows, FIELD_COLUMNS),
        "",
        f"### Targets (issue 11), at temperature {temperatures[0]:g}",
        "",
    ]
    rows_t = _targets(m, t, wrong, seed_dist, g, val_div, figs if len(figs) > 1 else [])
    if len(figs) > 1:
        lines += [
            f"Seed 0's dances, and the mean (lowest-highest) over {span}'s dances with the "
            "number of those seeds on which the target is met.",
            "",
            f"| measurement | result, seed 0 | {span} | target | seed 0 |",
            "|---|---|---|---|---|",
        ]
    else:  # seed 0 alone: no spread column
        lines += ["| measurement | result | target | |", "|---|---|---|---|"]
        rows_t = [r[:2] + r[3:] for r in rows_t]
    lines += ["| " + " | ".join(r) + " |" for r in rows_t]
    lines += ["", "### Genre", ""] + genre_lines(g) + music_genre_lines(dancer, held)
    lines += music_level_lines(dancer, held, clf, generate)
    lines += first_seconds_lines(dancer, held, clf, generate)
    lines += music_switch_lines(dancer, [list(test), val])
    if base_g is not None:
        lines += [
            "",
            "The deterministic LSTM-SA on the same songs: generated dances "
            f"{base_g['generated_accuracy']:.3f} ("
            + " ".join(base_g["generated_labels"])
            + "); switch delays "
            + ", ".join(f"{s['delay_s']:.0f} s" for s in base_g["switches"])
            + ".",
        ]
    lines += [
        "",
        f"![joint speed and beats]({rel[0].as_posix()})",
        "",
        f"![skeleton frames]({rel[1].as_posix()})",
        END,
    ]
    return "\n".join(lines) + "\n"


def write_section(md: Path, section: str) -> None:
    """Put ``section`` between the markers of ``md`` (appended when it has none)."""
    text = md.read_text() if md.is_file() else ""
    if START in text and END in text:
        a = text.index(START)
        b = text.index(END) + len(END)
        text = text[:a] + section.rstrip("\n") + text[b:]
    else:
        text = text.rstrip("\n") + "\n\n" + section
    with atomic_path(md) as tmp:
        tmp.write_text(text)


def sampling_section_command(args) -> int:
    from livedance.model import DETERMINISTIC_MODEL

    md = Path(args.sampling_section)
    baseline = args.baseline or (DETERMINISTIC_MODEL if DETERMINISTIC_MODEL.is_file() else None)
    section = sampling_section(
        args.data, args.model, baseline, Path(args.figures), md_dir=md.parent,
        clip=args.clip, seeds=args.seeds,
    )  # fmt: skip
    write_section(md, section)
    print(section)
    print(f"wrote the sampling section of {md}")
    return 0
