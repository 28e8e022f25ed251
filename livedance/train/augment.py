"""Tempo-stretched copies of a song's music features, for fitting the music genre estimator, and
the music heard louder or quieter, for training the sampling LSTM-SA.

The estimator (``sampling.fit_genre_estimator``) reads the genre from how the loudness and the
onsets repeat over a few seconds (the music context's autocorrelations) and from the features'
averages. Fit on a handful of songs of a genre, it learns that genre at their tempi only: the
train split's two cha-chas both beat at 125 bpm, and a held-out cha-cha at 107 bpm sounds like a
rumba to it. ``TrainConfig.genre_stretch`` fits it also on copies of the rarer genres' songs
played faster or slower, made here from the features themselves: the frames are resampled in
time (so every repeat comes sooner or later by the same factor), each onset and beat impulse
is moved to its new frame (not smeared, none lost or doubled), and the tempo feature is scaled
with the music. The timbre (the MFCCs) and the loudness stay as they were, as a dancer's music played a
little faster would keep them. Only the estimator sees the copies; the network trains on the
songs as they are.

A microphone hears a song at whatever level the room plays it, and the training songs were
recorded at different levels (the waltzes are quieter, so that a quiet song, or a loud one played
softly, sounded like a waltz to the estimator). ``level_offsets`` is how the normalised features
move one decibel louder (``FeatureConfig.level_change``: ``log_rms`` and ``mfcc_0`` alone);
``TrainConfig.level_db`` trains the network on chunks heard at random levels, and
``TrainConfig.genre_level_free`` fits the music genre estimator without the level.

A live stream starts wherever the song is when the microphone opens, and its feature extractor
starts there too (its beat tracker and tempo have not yet heard a beat), while every training
song's features were extracted from the song's start. ``fresh_starts`` gives the features of
streams started fresh through the live extractor at points within a song, for
``TrainConfig.genre_fresh_starts``: the estimator is also fit on their first seconds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from livedance.features import IMPULSES, TEMPO, FeatureConfig, extract_file


def stretch_features(
    features: np.ndarray,
    rate: float,
    names: Sequence[str],
    mean: np.ndarray,
    std: np.ndarray,
) -> np.ndarray:
    """Normalised features (T, F) of a song -> those of the song played ``rate`` times as fast,
    (round(T / rate), F) float32. ``names`` are the features' names; ``mean`` and ``std`` the
    normalisation (the tempo feature is scaled in its own units, then normalised again)."""
    rate = float(rate)
    if not (rate > 0 and np.isfinite(rate)):
        raise ValueError(f"a tempo stretch must be a positive number, not {rate!r}")
    f = np.asarray(features, dtype=np.float64)
    T = len(f)
    n = max(1, int(round(T / rate)))
    src = np.minimum(np.arange(n) * rate, T - 1)  # where each new frame lies in the old song
    frames = np.arange(T)
    out = np.stack([np.interp(src, frames, f[:, k]) for k in range(f.shape[1])], axis=1)
    names = list(names)
    for name in IMPULSES:  # each impulse once, at its new time; the column's low value elsewhere
        if name in names:
            k = names.index(name)
            low = f[:, k].min()
            out[:, k] = low
            on = np.flatnonzero(f[:, k] > low)
            out[np.minimum(np.round(on / rate).astype(np.int64), n - 1), k] = f[on, k]
    if TEMPO in names:
        k = names.index(TEMPO)
        m, s = float(mean[k]), float(std[k])
        out[:, k] = ((out[:, k] * s + m) * rate - m) / s
    return out.astype(np.float32)


def level_offsets(config: FeatureConfig, std: np.ndarray) -> np.ndarray:
    """(F,) float32: how much each normalised feature (``std``: the normalisation's spread)
    rises when the music is played one decibel louder (``FeatureConfig.level_change``)."""
    return (config.level_change() / np.asarray(std, np.float64)).astype(np.float32)


FRESH_S = 10.0  # seconds of a fresh stream: then the context's 10-s window is the song's own


def fresh_starts(
    audio_path, audio_start: float, duration: float, every_s: float, config: FeatureConfig
) -> list[np.ndarray]:
    """Raw features (``FRESH_S`` seconds each, at the live hop) of streams that start fresh, as
    a live session does, every ``every_s`` seconds into a song of ``duration`` seconds whose
    frame 0 is ``audio_start`` seconds into ``audio_path``; none where the song is too short."""
    return [
        extract_file(audio_path, config, start=audio_start + float(o), duration=FRESH_S)
        for o in np.arange(every_s, duration - FRESH_S, every_s)
    ]


__all__ = ["FRESH_S", "IMPULSES", "TEMPO", "fresh_starts", "level_offsets", "stretch_features"]
