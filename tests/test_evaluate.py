"""``livedance eval``: controls, metric rows, figures, the human kit and the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from livedance.cli.main import main
from livedance.data import Sequence
from livedance.errors import DataError
from livedance.eval import harness as ev
from livedance.eval import humankit, report
from livedance.eval.plots import write_figures
from livedance.features import FeatureConfig
from livedance.skeleton import DWM23

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "dwm"
FPS = 25.0
NAMES = FeatureConfig().names
BEAT = NAMES.index("beat")


def synthetic(name: str, n: int, seed: int) -> Sequence:
    """A song with a beat every 12 frames and a dancer swaying at its own pace."""
    rng = np.random.default_rng(seed)
    feats = rng.normal(size=(n, len(NAMES))).astype(np.float32)
    feats[:, BEAT] = 0.0
    feats[::12, BEAT] = 1.0
    base = rng.normal(size=(23, 3)).astype(np.float32) * 0.3
    t = np.arange(n)[:, None, None]
    sway = np.sin(2 * np.pi * t / (20 + 5 * seed) + rng.uniform(0, 6, size=(1, 23, 3))) * 0.05
    poses = (base[None] + sway).astype(np.float32)
    return Sequence(
        name,
        "W",
        feats,
        poses,
        np.ones((n, 23), bool),
        np.zeros((n, 3), np.float32),
        FPS,
        DWM23,
        Path("song.mp3"),
        0.0,
    )


@pytest.fixture(scope="module")
def songs() -> tuple[list[Sequence], ev.Reference]:
    train = [synthetic(f"train_{i}", 150, i) for i in range(3)]
    test = [synthetic(f"test_{i}", 120 + 10 * i, 10 + i) for i in range(3)]
    return test, ev.build_reference(train, DWM23, FPS)


def oracle(seqs: list[Sequence]):
    """A 'model' that dances the real dance of whatever song it hears."""
    by_music = {s.features.tobytes(): s.poses for s in seqs}
    return lambda features: by_music[np.asarray(features).tobytes()]


def test_controls_have_the_answers_they_must(songs) -> None:
    test, ref = songs
    rows, dances = ev.evaluate_methods(test, ref, NAMES)
    assert list(rows) == [ev.GROUND_TRUTH, ev.STATIC, ev.OTHER_DANCE]
    truth, static, other = rows[ev.GROUND_TRUTH], rows[ev.STATIC], rows[ev.OTHER_DANCE]
    for key in ev.SIM_KEYS:
        assert truth[f"cosA {key}"] == pytest.approx(1.0)
    assert truth["ratio M2"] > 1.0 > other["ratio M2"]
    assert truth["bone err"] < other["bone err"]
    assert static["speed m/s"] == 0.0 and static["freeze"] == 1.0 and static["beat align"] == 0.0
    assert static["diversity"] == pytest.approx(0.0)
    # the other song's dance is the same set of real dances, shuffled between songs
    for key in ("FID_k", "FID_g", "diversity", "speed m/s", "jerk m/s3"):
        assert other[key] == pytest.approx(truth[key])
    assert truth["FID_k"] < static["FID_k"]
    np.testing.assert_array_equal(dances[ev.OTHER_DANCE][0], test[1].poses)


def test_a_model_that_dances_the_real_dance_scores_like_the_real_dance(songs) -> None:
    test, ref = songs
    rows, _ = ev.evaluate_methods(test, ref, NAMES, generate=oracle(test))
    assert list(rows) == list(ev.METHODS)
    for key, value in rows[ev.GROUND_TRUTH].items():
        assert rows[ev.MODEL][key] == pytest.approx(value, nan_ok=True)
        assert rows[ev.WRONG_SONG][key] == pytest.approx(rows[ev.OTHER_DANCE][key], nan_ok=True)
    checks = ev.music_checks(rows)
    assert any(c.startswith("ratio a=0.5") and " beats " in c for c in checks)


def test_missing_beat_dimension_is_a_data_error(songs) -> None:
    test, ref = songs
    with pytest.raises(DataError, match="'beat'"):
        ev.evaluate_dances([s.poses for s in test], test, ref, NAMES[:20])


def test_clip_sequence_keeps_everything_aligned() -> None:
    s = synthetic("x", 100, 0)
    c = ev.clip_sequence(s, 2.0)
    assert len(c.features) == len(c.poses) == len(c.mask) == len(c.root) == 50
    assert ev.clip_sequence(s, 10.0) is s


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (1.0, "1.000"),
        (0.12345, "0.123"),
        (float("nan"), "n/a"),
        (12345.0, "1.23e+04"),
        (0.0, "0.000"),
        (0.0001, "0.0001"),
    ],
)
def test_number_format(value: float, text: str) -> None:
    assert report.fmt(value) == text


def test_markdown_table_layout() -> None:
    text = ev.markdown_table({"a": {"x": 1.0, "y": 2.0}, "b": {"x": 0.5}}, ["x", "y"])
    assert text.splitlines() == [
        "| method | x | y |",
        "|---|---:|---:|",
        "| a | 1.000 | 2.000 |",
        "| b | 0.500 | n/a |",
    ]


def test_figures_are_written(songs, tmp_path: Path) -> None:
    test, ref = songs
    paths = write_figures(tmp_path, test[0], test[1].poses, ref, NAMES, label="x")
    assert [p.name for p in paths] == ["m1.png", "m2.png", "beats.png", "skeletons.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*"))  # no temporary files left


# ---------------------------------------------------------------------------------------------
# human kit


def test_kit_plan_is_a_shuffled_blind_cover() -> None:
    seqs = [synthetic(f"s{i}", 50, i) for i in range(4)]
    plan = humankit.kit_plan(seqs, 2, humankit.KIT_METHODS, seed=0)
    assert [e["clip"] for e in plan] == [f"clip_{k:03d}" for k in range(1, 7)]
    assert sorted((e["song"], e["method"]) for e in plan) == sorted(
        (i, m) for i in range(2) for m in humankit.KIT_METHODS
    )
    assert [e["method"] for e in plan] != [m for _ in range(2) for m in humankit.KIT_METHODS]


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture
def kit(tmp_path: Path) -> Path:
    write(
        tmp_path / "key.csv",
        "clip,method,sequence,seconds\n"
        "clip_001,model,A,20\nclip_002,ground truth,A,20\nclip_003,model,B,20\n",
    )
    return tmp_path


def test_tabulate_gives_table_1(kit: Path, capsys) -> None:
    write(
        kit / "r1.csv",
        "clip,rater,similarity,natural,fit,richness,comment\n"
        "clip_001,ann,2,3,4,,\nclip_002,ann,5,5,5,5,\nclip_003,ann,4,1,2,3,ok\n",
    )
    write(
        kit / "r2.csv",
        "clip,rater,similarity,natural,fit,richness,comment\nclip_001,bob,3,3,3,3,\n",
    )
    assert main(["eval", "--tabulate", str(kit / "r1.csv"), str(kit / "r2.csv")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| method | similarity | natural | fit | richness |"
    assert lines[2] == (
        "| model | 3.00 ± 0.82 (n=3) | 2.33 ± 0.94 (n=3) | 3.00 ± 0.82 (n=3) | 3.00 ± 0.00 (n=2) |"
    )
    assert lines[3].startswith("| ground truth | 5.00 ± 0.00 (n=1) |")


@pytest.mark.parametrize(
    ("sheet", "message"),
    [
        ("clip,rater,similarity,natural,fit,richness\nclip_001,a,7,1,1,1\n", "outside 1..5"),
        ("clip,rater,similarity,natural,fit,richness\nclip_001,a,good,1,1,1\n", "not a number"),
        ("clip,rater,similarity,natural,fit,richness\nclip_099,a,1,1,1,1\n", "not in"),
        ("clip,rater,similarity\nclip_001,a,1\n", "lacks the column"),
        ("", "has no rows"),
    ],
)
def test_bad_sheets_are_one_line_errors(kit: Path, capsys, sheet: str, message: str) -> None:
    path = write(kit / "bad.csv", sheet)
    assert main(["eval", "--tabulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("livedance: error: ") and message in err and err.count("\n") == 1


# ---------------------------------------------------------------------------------------------
# the command on the real dataset


def test_missing_model_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    assert main(["eval", "--model", str(tmp_path / "none.pt"), "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("livedance: error: ") and "none.pt" in err


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A real (tiny, barely trained) checkpoint: a few steps on two songs of the dataset."""
    import torch

    from livedance.data import load_dataset, split_sequences
    from livedance.model.checkpoint import save_checkpoint
    from livedance.model.network import ModelConfig
    from livedance.model.poses import pose_channel_names
    from livedance.train.config import TrainConfig
    from livedance.train.loop import train_model

    torch.set_num_threads(1)
    split = split_sequences(load_dataset(DATA))
    train = [ev.clip_sequence(s, 8.0) for s in split.train[:2]]
    val = [ev.clip_sequence(s, 8.0) for s in split.val[:1]]
    mc = ModelConfig(
        arch="lstm",
        n_features=len(NAMES),
        pose_dim=len(pose_channel_names(DWM23)),
        hidden=8,
        enc_layers=1,
        dec_layers=1,
        lookback=3,
    )
    tc = TrainConfig(
        epochs=1, chunk=10, batch_size=4, chunks_per_epoch=8, warmup_epochs=0, threads=1
    )
    res = train_model(train, val, mc, tc, DWM23, progress=False)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, res.model, skeleton=DWM23, feature_config=FeatureConfig(), norm=res.norm)
    return path


def test_how_much_genre_is_left_at_other_levels() -> None:
    import dataclasses
    import re

    from livedance.eval import genre as G
    from livedance.eval.sampled import LEVELS_DB, music_level_lines
    from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL
    from livedance.model.dancer import load_dancer
    from livedance.model.sampling import CONTEXT_WARMUP

    songs = [dataclasses.replace(synthetic(f"s_{i}", 300 + 20 * i, 20 + i), genre=g)
             for i, g in enumerate("CWR")]  # fmt: skip
    clf = G.fit([s.poses for s in songs], [s.genre for s in songs], DWM23, FPS)
    dancer = load_dancer(SAMPLING_MODEL)
    made = []

    def generate(f: np.ndarray) -> np.ndarray:
        made.append(f)
        return dancer.generate(f, seed=0)[0]

    (line,) = music_level_lines(dancer, songs, clf, generate)
    found = re.findall(r"([+-]\d+) dB: the estimator names (\d) and the dances are (\d) of 3", line)
    assert [float(db) for db, _, _ in found] == list(LEVELS_DB)
    change = dancer.feature_config.level_change().astype(np.float32)
    codes = dancer.checkpoint.training["genres"]
    for (_, heard, danced), level in zip(found, LEVELS_DB):
        fs = [s.features + np.float32(level) * change for s in songs]
        names = [codes[int(np.bincount(dancer.music_genre(f)[CONTEXT_WARMUP:].argmax(1)).argmax())]
                 for f in fs]  # fmt: skip
        assert int(heard) == sum(n == s.genre for n, s in zip(names, songs))
        dances = [clf.classify(dancer.generate(f, seed=0)[0]) for f in fs]
        assert int(danced) == sum(d == s.genre for d, s in zip(dances, songs))
    # the level moved log_rms and mfcc_0 alone, by the decibels asked
    k = dancer.feature_config.index("log_rms")
    np.testing.assert_allclose(
        made[0][:, k] - songs[0].features[:, k], LEVELS_DB[0] / 20, rtol=1e-5
    )
    assert np.count_nonzero((made[0] - songs[0].features).any(0)) == 2
    assert music_level_lines(load_dancer(DETERMINISTIC_MODEL), songs, clf, generate) == []


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="shared dataset not present")
def test_eval_command_on_the_dataset(tiny_checkpoint: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "eval"
    assert (
        main(
            [
                "eval",
                "--model",
                str(tiny_checkpoint),
                "--data",
                str(DATA),
                "--out",
                str(out),
                "--clip",
                "10",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "| ground truth |" in text and "| model, wrong song |" in text
    report = json.loads((out / "metrics.json").read_text())
    assert list(report["rows"]) == list(ev.METHODS)
    assert report["rows"][ev.GROUND_TRUTH]["cosA M1"] == pytest.approx(1.0)
    assert len(report["sequences"]) == 6
    assert "Genre from motion" in text and "leave one sequence out" in text
    g = report["genre"]
    assert 0.9 <= g["loso_accuracy"] <= 1.0 and len(g["generated_labels"]) == 12
    assert {s["from"][6] + s["to"][6] for s in g["switches"]} >= {"CR", "RC", "CW", "WC"}
    assert sorted(p.name for p in out.glob("*.png")) == [
        "beats.png",
        "m1.png",
        "m2.png",
        "skeletons.png",
    ]


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="shared dataset not present")
def test_unknown_sequence_is_named(tiny_checkpoint: Path, capsys) -> None:
    argv = ["eval", "--model", str(tiny_checkpoint), "--data", str(DATA), "--seq", "NOPE"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--seq NOPE is not in the test split" in err and "DANCE_" in err


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="shared dataset not present")
def test_human_kit_is_blind_and_complete(tiny_checkpoint: Path, tmp_path: Path, capsys) -> None:
    kit = tmp_path / "kit"
    argv = [
        "eval",
        "--human-kit",
        str(kit),
        "--model",
        str(tiny_checkpoint),
        "--data",
        str(DATA),
        "--n",
        "1",
        "--seconds",
        "1",
    ]
    assert main(argv) == 0
    clips = sorted(p.name for p in kit.glob("*.mp4"))
    assert clips == ["clip_001.mp4", "clip_002.mp4", "clip_003.mp4"]
    key = (kit / "key.csv").read_text().splitlines()
    assert key[0] == "clip,method,sequence,seconds"
    assert sorted(line.split(",")[0] for line in key[1:]) == [c[:-4] for c in clips]
    sheet = (kit / "sheet.csv").read_text()
    assert sheet.splitlines()[0] == "clip,rater,similarity,natural,fit,richness,comment"
    assert "model" not in sheet and "truth" not in sheet  # blind
    # an unfilled sheet tabulates to an empty Table 1
    capsys.readouterr()
    assert main(["eval", "--tabulate", str(kit / "sheet.csv")]) == 0
    out = capsys.readouterr().out
    assert "| model | n/a | n/a | n/a | n/a |" in out


def test_seed_distance_is_zero_for_one_dance_and_positive_for_two(songs) -> None:
    test, ref = songs
    same = ev.seed_distance(lambda f, k: oracle(test)(f), test, ref)
    assert same == 0.0
    noisy = ev.seed_distance(
        lambda f, k: oracle(test)(f) + np.random.default_rng(k).normal(0, 0.01, (len(f), 23, 3)),
        test, ref,
    )  # fmt: skip
    assert noisy > 0


def test_sampling_section_replaces_only_its_part(tmp_path: Path) -> None:
    from livedance.eval.sampled import END, START, write_section

    md = tmp_path / "r.md"
    md.write_text("# Results\n\nbefore\n")
    write_section(md, f"{START}\nfirst\n{END}\n")
    write_section(md, f"{START}\nsecond\n{END}\n")
    text = md.read_text()
    assert text.startswith("# Results\n\nbefore\n") and "second" in text and "first" not in text
    assert text.count(START) == 1


def test_diversity_ratio_and_what_the_music_genre_estimator_hears(songs) -> None:
    import re

    from livedance.eval.sampled import _diversity_ratio, music_genre_lines
    from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL
    from livedance.model.dancer import load_dancer

    test, ref = songs
    assert _diversity_ratio([s.poses for s in test], test, ref, FPS) == pytest.approx(1.0)
    assert _diversity_ratio([test[0].poses] * len(test), test, ref, FPS) == 0.0
    (line,) = music_genre_lines(load_dancer(SAMPLING_MODEL), test)
    heard = re.findall(r"(test_\d) ([CRTW]) \((\d+)%\)", line)
    assert [h[0] for h in heard] == [s.name for s in test]
    assert all(0 < int(h[2]) <= 100 for h in heard)
    assert music_genre_lines(load_dancer(DETERMINISTIC_MODEL), test) == []


def test_when_the_music_genre_estimator_follows_each_chain(songs) -> None:
    import dataclasses
    import re

    from livedance.eval.genre import follow_delay, switch_pairs
    from livedance.eval.sampled import music_switch_lines
    from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL
    from livedance.model.dancer import load_dancer

    test = [dataclasses.replace(s, genre=g) for s, g in zip(songs[0], "CWR")]
    dancer = load_dancer(SAMPLING_MODEL)
    (line,) = music_switch_lines(dancer, [test, test[:2]])
    chains = re.findall(r"(test_\d) -> (test_\d) after (inf|\d+) s", line)
    pairs = switch_pairs(test) + switch_pairs(test[:2])
    assert [(a, b) for a, b, _ in chains] == [(test[i].name, test[j].name) for i, j in pairs]
    # each delay is the switch rule on the estimator's reading once a second
    a, b = test[pairs[0][0]], test[pairs[0][1]]
    p = dancer.music_genre(np.concatenate([a.features, b.features]))
    codes = dancer.checkpoint.training["genres"]
    frames = np.arange(int(FPS) - 1, len(p), int(FPS))
    labels = [codes[k] for k in p[frames].argmax(1)]
    want = follow_delay((frames + 1) / FPS, labels, len(a.features) / FPS, b.genre)
    assert chains[0][2] == f"{want:.0f}"
    assert music_switch_lines(load_dancer(DETERMINISTIC_MODEL), [test]) == []


@pytest.mark.skipif(not DATA.is_dir(), reason="shared dataset not present")
def test_the_first_seconds_of_a_stream_danced_and_heard() -> None:
    import dataclasses
    import re

    from livedance.eval import genre as G
    from livedance.eval.sampled import FIRST_SECONDS, FRESH_EVERY_S, first_seconds_lines
    from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL
    from livedance.model.dancer import load_dancer
    from livedance.train.augment import fresh_starts

    audio = DATA / "DANCE_C_2" / "audio.mp3"  # 32 s songs: one stream started fresh, at 20 s
    songs = [dataclasses.replace(synthetic(f"s_{i}", 800, 20 + i), genre=g, audio_path=audio,
                                 audio_start=1.0 + 5 * i) for i, g in enumerate("CWR")]  # fmt: skip
    clf = G.fit([s.poses for s in songs], [s.genre for s in songs], DWM23, FPS)
    dancer = load_dancer(SAMPLING_MODEL)

    def generate(f: np.ndarray) -> np.ndarray:
        return dancer.generate(f, seed=0)[0]

    danced, heard = first_seconds_lines(dancer, songs, clf, generate)
    found = re.findall(r"the first (\d+) s of (\d) \(the real dances: (\d)\)", danced)
    assert [int(sec) for sec, _, _ in found] == list(FIRST_SECONDS) and "of 3 songs" in danced
    for sec, n, real in found:
        cut = int(sec) * 25
        assert int(n) == sum(clf.classify(generate(s.features)[:cut]) == s.genre for s in songs)
        assert int(real) == sum(clf.classify(s.poses[:cut]) == s.genre for s in songs)
    codes = dancer.checkpoint.training["genres"]
    shares = []
    for s in songs:
        (raw,) = fresh_starts(audio, s.audio_start, s.duration, FRESH_EVERY_S,
                              dancer.feature_config)  # fmt: skip
        shares.append(
            np.mean([codes[k] == s.genre for k in dancer.music_genre(raw).argmax(1)[25:]])
        )
    assert "on 3 streams started fresh every 20 s" in heard
    assert f"{np.mean(shares):.0%} of their frames from 1 s to 10 s" in heard
    plain = first_seconds_lines(load_dancer(DETERMINISTIC_MODEL), songs, clf, generate)
    assert len(plain) == 1  # no estimator to hear them


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="shared dataset not present")
def test_sampling_section_dances_each_song_once_per_seed_and_temperature(
    tmp_path: Path, monkeypatch
) -> None:
    import hashlib

    from helpers import tiny_checkpoint

    from livedance.eval.sampled import sampling_section
    from livedance.model.dancer import Dancer

    made: list[tuple[bytes, int, float]] = []
    real_generate = Dancer.generate

    def counted(self, features, *args, seed: int = 0, **kw):
        made.append((hashlib.sha1(np.ascontiguousarray(features).tobytes()).digest(), seed,
                     self.temperature))  # fmt: skip
        return real_generate(self, features, *args, seed=seed, **kw)

    monkeypatch.setattr(Dancer, "generate", counted)
    ckpt = tiny_checkpoint(tmp_path / "s.pt", model_args={"mixtures": 2})
    text = sampling_section(str(DATA), ckpt, None, tmp_path / "fig", temperatures=(1.0, 0.0),
                            seeds=2, md_dir=tmp_path, clip=6.0, log=lambda *a: None)  # fmt: skip
    assert "### Targets (issue 11)" in text and "genre switch delay" in text
    assert "| seeds 0-1 |" in text and "of 12 songs; met on" in text
    assert len(made) == len(set(made))  # no dance is made twice
    at_t1 = [m for m in made if m[2] == 1.0]
    # seed 0: the 12 held-out songs (the wrong songs are test songs: no more), the 6 chains of
    # the test songs and the 6 of the validation songs; seed 1: the 12 songs, the 6 test chains
    assert {m[1] for m in at_t1} == {0, 1} and len(at_t1) == 12 + 12 + 12 + 6
    assert len([m for m in made if m[2] == 0.0]) == 6
    one = sampling_section(str(DATA), ckpt, None, tmp_path / "fig", temperatures=(1.0,),
                           seeds=1, md_dir=tmp_path, clip=6.0, log=lambda *a: None)  # fmt: skip
    targets = one[one.index("### Targets") : one.index("### Genre")]
    assert "| measurement | result | target | |" in targets and "seeds 0-" not in targets
    assert all(row.count("|") == 5 for row in targets.splitlines() if row.startswith("| "))
