"""Tests of livedance.eval.genre: the motion genre classifier, its accuracy and the switch delay."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from livedance.data import Sequence
from livedance.eval import genre
from livedance.skeleton import DWM23

FPS = 25.0


def dance(kind: str, seconds: float, seed: int) -> np.ndarray:
    """A synthetic dance: 'W' sways slowly every 3 beats, 'C' steps fast every 2."""
    rng = np.random.default_rng(seed)
    n = int(seconds * FPS)
    t = np.arange(n)[:, None, None] / FPS
    base = rng.normal(size=(1, 23, 3)) * 0.3
    period, amp = (1.8, 0.04) if kind == "W" else (0.6, 0.09)
    phase = np.random.default_rng(ord(kind)).uniform(0, 6, size=(1, 23, 3))  # per genre
    wobble = rng.normal(size=(n, 23, 3)) * 0.002
    return (base + amp * np.sin(2 * np.pi * t / period + phase) + wobble).astype(np.float32)


def seq(name: str, kind: str, seconds: float, seed: int) -> Sequence:
    poses = dance(kind, seconds, seed)
    n = len(poses)
    feats = np.zeros((n, 28), np.float32)
    return Sequence(name, kind, feats, poses, np.ones((n, 23), bool), None, FPS, DWM23,
                    Path("x.mp3"), 0.0)  # fmt: skip


def test_classifier_tells_the_genres_apart_and_loso_is_right() -> None:
    dances = [dance(k, 40, i) for i, k in enumerate("WWWCCC")]
    genres = list("WWWCCC")
    clf = genre.fit(dances, genres, DWM23, FPS)
    assert clf.genres == ["C", "W"]
    assert clf.classify(dance("W", 30, 50)) == "W" and clf.classify(dance("C", 30, 51)) == "C"
    acc, labels = genre.loso_accuracy(dances, genres, DWM23, FPS)
    assert acc == 1.0 and labels == genres
    assert genre.majority_share(list("WWWC")) == 0.75


def test_window_features_have_a_fixed_size_and_short_dances_are_handled() -> None:
    feats, ends = genre.windows(dance("W", 30, 0), DWM23, FPS)
    assert feats.shape[1] == len(genre.window_features(dance("W", 10, 0), DWM23, FPS))
    assert ends[0] == 250 and np.all(np.diff(ends) == 50)
    short, _ = genre.windows(dance("W", 4, 0), DWM23, FPS)
    assert len(short) == 1  # one window over what there is
    clf = genre.fit([dance("W", 30, 0), dance("C", 30, 1)], ["W", "C"], DWM23, FPS)
    assert clf.classify(dance("W", 0.1, 0)) == "?"


def test_switch_delay_follows_a_change_and_never_is_infinite() -> None:
    clf = genre.fit([dance(k, 40, i) for i, k in enumerate("WWCC")], list("WWCC"), DWM23, FPS)
    stream = np.concatenate([dance("W", 40, 7), dance("C", 40, 8)])
    delay, times, labels = genre.switch_delay(clf, stream, 40.0, "C")
    assert 0 < delay <= 10 and labels[0] == "W" and labels[-1] == "C"
    assert len(times) == len(labels)
    never, _, _ = genre.switch_delay(clf, dance("W", 80, 9), 40.0, "C")
    assert never == float("inf")


def test_follow_delay_is_the_switch_rule_on_any_reading() -> None:
    times = np.arange(1.0, 11.0)
    labels = list("WWWWCWCCCC")  # the change at 3.5 s
    assert genre.follow_delay(times, labels, 3.5, "C") == 1.5  # 5 of the 6 readings from 5 s
    assert genre.follow_delay(times, list("WWWWCWWCCC"), 3.5, "C") == 4.5  # 4 of 6: from 8 s
    assert genre.follow_delay(times, labels, 3.5, "R") == float("inf")
    assert genre.follow_delay(times, labels, 20.0, "C") == float("inf")  # nothing after it


def test_genre_report_on_synthetic_songs() -> None:
    train = [seq(f"t{i}", k, 40, i) for i, k in enumerate("WWCC")]
    held = [seq("hW", "W", 30, 20), seq("hC", "C", 30, 21)]
    truth = {s.features.tobytes() + s.genre.encode(): s.poses for s in held}

    def still(features: np.ndarray) -> np.ndarray:  # a dancer who never moves: a 'W'?
        return np.zeros((len(features), 23, 3), np.float32) + np.linspace(0, 1e-4, 23)[:, None]

    r = genre.genre_report(train, held, still, loso=True)
    assert r["real_accuracy"] == 1.0 and r["loso_accuracy"] == 1.0
    assert r["generated_accuracy"] <= 0.5 and r["majority"] == 0.5
    assert [(s["from"], s["to"]) for s in r["switches"]] == [("hW", "hC"), ("hC", "hW")]
    assert r["switches"][0]["real_delay_s"] <= 10
    lines = genre.genre_lines(r)
    assert any("leave one sequence out" in x for x in lines) and any("switch" in x for x in lines)
    assert truth  # the real dances were not needed by the model
    more = [seq("vC", "C", 30, 22), seq("vW", "W", 30, 23)]  # the chains of more songs too
    r2 = genre.genre_report(train, held, still, loso=False, switch_also=more)
    assert r2["switches"] == r["switches"]
    assert [(s["from"], s["to"]) for s in r2["switches_also"]] == [("vC", "vW"), ("vW", "vC")]
    assert sum("switch vC -> vW" in x for x in genre.genre_lines(r2)) == 1
