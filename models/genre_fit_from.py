"""The music genre estimator on the first seconds of a stream: fit from an earlier frame of each
song (``TrainConfig.genre_fit_from``) and on streams started fresh within the songs
(``TrainConfig.genre_fresh_starts``): the table of the model card's "The first seconds of a
stream".

    .venv/bin/python models/genre_fit_from.py

The estimator reads the music context over the last 10 s; fit from frame 250 (10 s in, the
estimators before stop 31) it never saw a context of a stream's first seconds, whose averages
are over fewer frames, nor the features of an extractor that has just started (its beat tracker
and tempo start again), as a live session's are wherever it starts in a song. For each form it
fits ``sampling.fit_genre_estimator`` as the default recipe does (the default's context form,
the level-free fit, the copies of the rarer genres' songs at 0.8-1.2 times the tempo, the fresh
streams' too: ``loop.fresh_contexts``) and prints:

- leaving one song out over the train and validation songs (each fit without the song and its
  copies): the songs named right (the genre named most after the first 10 s), the share of their
  frames after the first 10 s named right, and the share of their frames from 1 s to 10 s named
  right (a fresh stream's first seconds);
- fit on the train split, on the 12 held-out songs (validation and test): the same three;
- the share of the first 1-10 s named right of streams started fresh every 10 s within the 12
  held-out songs through the live extractor (``augment.fresh_starts``: a live session's start);
- on the chains of two held-out songs of ``livedance eval``'s genre switch (6 of the test songs,
  6 of the validation songs, each one stream): how many the estimator follows within 10 s (the
  switch rule on its reading once a second, ``genre.follow_delay``), and each chain's delay.

About 20 minutes on two cores.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "models"))

from genre_estimators import RARER, normalised_songs  # noqa: E402

from livedance.eval import genre as G  # noqa: E402
from livedance.features import FeatureConfig  # noqa: E402
from livedance.model.network import ModelConfig  # noqa: E402
from livedance.model.sampling import (  # noqa: E402
    CONTEXT_WARMUP,
    context_indices,
    fit_genre_estimator,
    genre_probabilities,
    music_context,
)
from livedance.train.loop import (  # noqa: E402
    contexts_and_copies,
    fresh_contexts,
    level_context_columns,
)

FORMS = [  # (fit from frame, fresh streams every this many seconds within each song, 0: none)
    (250, 0.0),  # the estimators before stop 31
    (150, 0.0),
    (100, 0.0),  # trained at stop 31: not chosen (models/README.md)
    (75, 0.0),
    (50, 0.0),
    (25, 0.0),
    (250, 20.0),
    (100, 20.0),
    (50, 20.0),  # the default since stop 31
]
DEFAULT = ModelConfig(context=37, context_means=True, context_window=250, context_stds=True,
                      genre_input=4)  # configs/lstm-sa-sampling.toml's context  # fmt: skip
FPS = 25


def main() -> None:
    split, norm, songs = normalised_songs()
    names = FeatureConfig().names
    channels = context_indices(names)
    genres = sorted({s.genre for s in split.train})
    exclude = level_context_columns(DEFAULT)

    def context(f: np.ndarray) -> np.ndarray:
        return music_context(f, channels, *DEFAULT.context_form)

    def with_copies(f: np.ndarray, genre: str) -> list[np.ndarray]:  # as ``livedance train``
        rates = RARER if genre != "W" else ()
        return [c for c, _ in contexts_and_copies(f, genre, rates, norm, DEFAULT)]

    def fresh(s, every: float, rates=RARER) -> list[np.ndarray]:  # with the rarer genres' copies
        return [c for c, _ in fresh_contexts([s], every, rates, norm, DEFAULT, commonest="W")]

    seqs = {s.name: s for part in (split.train, split.val, split.test) for s in part}
    plain = {k: context(v[2]) for k, v in songs.items()}
    copies = {k: with_copies(v[2], v[1])[1:] if v[0] != "test" else [] for k, v in songs.items()}
    started = {  # each pool song's fresh streams every 20 s, with their copies
        k: fresh(seqs[k], 20.0) for k, v in songs.items() if v[0] != "test"
    }
    held = [s for part in (split.test, split.val) for s in part]
    live = {s.name: fresh(s, 10.0, ()) for s in held}  # to judge, every 10 s, no copies
    chains = []  # (context of the stream, frames of the first song, the second song's genre)
    for part in (split.test, split.val):
        for i, j in G.switch_pairs(part):
            a, b = part[i].name, part[j].name
            f = np.concatenate([songs[a][2], songs[b][2]])
            chains.append((context(f), len(songs[a][2]), songs[b][1]))

    def fit(pool: list[str], skip: int, every: float):
        xs, ys = [], []
        for k in pool:
            more = [plain[k], *copies[k]] + (started[k] if every else [])
            xs += more
            ys += [genres.index(songs[k][1])] * len(more)
        return fit_genre_estimator(xs, ys, len(genres), skip=skip, exclude=exclude)

    def reading(est, name: str) -> tuple[bool, float, float]:
        lab = genre_probabilities(plain[name], *est).argmax(1)
        g = genres.index(songs[name][1])
        named = int(np.bincount(lab[CONTEXT_WARMUP:], minlength=len(genres)).argmax()) == g
        return named, float(np.mean(lab[CONTEXT_WARMUP:] == g)), float(np.mean(lab[FPS:250] == g))

    def cells(rows: list) -> str:
        r = np.asarray(rows, np.float64)
        return f"{int(r[:, 0].sum())} | {r[:, 1].mean():.2f} | {r[:, 2].mean():.2f}"

    def live_right(est) -> float:
        per = []
        for s in held:
            g = genres.index(s.genre)
            per.append(np.mean([np.mean(genre_probabilities(c, *est).argmax(1)[FPS:] == g)
                                for c in live[s.name]]))  # fmt: skip
        return float(np.mean(per))

    print("| fit from frame | fresh streams every | LOSO named (35) | LOSO right | LOSO first "
          "1-10 s | held-out named (12) | held-out right | held-out first 1-10 s | held-out "
          "fresh streams, 1-10 s | test chains within 10 s (6) | validation chains (6) | "
          "delays (s) |")  # fmt: skip
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    pool = [k for k, v in songs.items() if v[0] in ("train", "val")]
    for skip, every in FORMS:
        loso = [reading(fit([q for q in pool if q != k], skip, every), k) for k in pool]
        est = fit([k for k, v in songs.items() if v[0] == "train"], skip, every)
        out = [reading(est, s.name) for s in held]
        delays = []
        for c, n, genre in chains:
            p = genre_probabilities(c, *est)
            frames = np.arange(FPS - 1, len(p), FPS)  # a reading once a second
            labels = [genres[k] for k in p[frames].argmax(1)]
            delays.append(G.follow_delay((frames + 1) / FPS, labels, n / FPS, genre))
        d = np.asarray(delays)
        print(f"| {skip} | {f'{every:.0f} s' if every else '-'} | {cells(loso)} | {cells(out)} | "
              f"{live_right(est):.2f} | {int((d[:6] <= 10).sum())} | {int((d[6:] <= 10).sum())} | "
              f"{', '.join(f'{x:.0f}' for x in d)} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
