"""The tempo clock's tables (``ModelConfig.tempo_follow``, ``livedance.model.clock``), from the
training songs: each genre's onset-strength repeats on the log-lag axis, and whether the genre's
songs read reliably against them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from livedance.model.clock import BINS, COLUMN, HOP, WINDOW, lag_profile, read_rate
from livedance.model.clock import RELIABLE as _RELIABLE
from livedance.train.augment import stretch_features

SKIP = 250  # frames (10 s) of a song's start left out of its windows
RATES = (0.8, 1.0, 1.25)  # how fast the training songs are played for the reliability check
TOLERANCE = 0.05  # a reading this close to the rate played is right
MIN_SONGS = 3  # a genre of fewer training songs is not followed: its template is of one or two


def song_windows(x: np.ndarray) -> list[np.ndarray]:
    """The windows a clock reads of one song's onset strength ``x`` (T,): ``WINDOW`` frames,
    every ``HOP``, from ``SKIP`` on."""
    return [x[a : a + WINDOW] for a in range(SKIP, len(x) - WINDOW + 1, HOP)]


def song_profiles(x: np.ndarray) -> list[np.ndarray]:
    """The ``lag_profile`` of each of ``song_windows(x)``."""
    return [lag_profile(w) for w in song_windows(x)]


def template(songs: Sequence[np.ndarray]) -> np.ndarray:
    """(BINS,) float64: the mean ``lag_profile`` of the windows of ``songs`` (onset strengths),
    of unit length (zeros where there are none)."""
    return mean_profile([p for x in songs for p in song_profiles(x)])


def mean_profile(profiles: Sequence[np.ndarray]) -> np.ndarray:
    """(BINS,) float64: the mean of ``lag_profile``s already taken, of unit length (zeros where
    there are none): ``template``'s curve."""
    if not len(profiles):
        return np.zeros(BINS)
    t = np.mean(profiles, axis=0)
    return t / np.linalg.norm(t)


def tempo_tables(
    features: Sequence[np.ndarray], genres: Sequence[str], names: Sequence[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The training songs' raw ``features`` (each (T, F), columns ``names``) and genre codes ->
    the clock's tables, per genre in sorted order: the template (G, BINS) float32 of all the
    genre's songs; 1 (G,) float32 where the genre is followed, else 0; and the share (G,) of its
    songs' windows that a template of its other songs reads within ``TOLERANCE`` of the rate
    each is played at (``RATES``; NaN for a genre of one song). A genre is followed where that
    share is at least ``RELIABLE`` and it has at least ``MIN_SONGS`` songs: the data's waltzes
    (28, at one tempo); its two training cha-chas read each other at 0.8, 1 and 1.25 times, but
    followed, the held-out cha-cha, whose music reads 7% slower, is danced slower and nearer the
    other genres (models/README.md "The tempo clock")."""
    names = list(names)
    col = names.index(COLUMN)
    flat = np.zeros(len(names)), np.ones(len(names))
    order = sorted(set(genres))
    onset = [np.asarray(f[:, col], np.float64) for f in features]
    tables = np.zeros((len(order), BINS), np.float32)
    share = np.full(len(order), np.nan)
    for gi, g in enumerate(order):
        mine = [i for i, code in enumerate(genres) if code == g]
        profiles = {i: song_profiles(onset[i]) for i in mine}  # each song's, taken once
        tables[gi] = mean_profile([p for i in mine for p in profiles[i]])
        if len(mine) < 2:
            continue
        right = []
        for i in mine:
            others = mean_profile([p for j in mine if j != i for p in profiles[j]])
            for rate in RATES:
                x = stretch_features(features[i], rate, names, *flat)[:, col]
                for w in song_windows(np.asarray(x, np.float64)):
                    right.append(abs(read_rate(others, lag_profile(w))[0] / rate - 1) < TOLERANCE)
        if right:
            share[gi] = float(np.mean(right))
    songs = np.array([sum(code == g for code in genres) for g in order])
    reliable = ((np.nan_to_num(share, nan=0.0) >= _RELIABLE) & (songs >= MIN_SONGS)).astype(
        np.float32
    )
    return tables, reliable, share


__all__ = [
    "MIN_SONGS",
    "RATES",
    "SKIP",
    "TOLERANCE",
    "mean_profile",
    "song_profiles",
    "song_windows",
    "template",
    "tempo_tables",
]
