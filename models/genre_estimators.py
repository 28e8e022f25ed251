"""Which songs the music genre estimator hears right, fit on the training songs alone or also on
tempo-stretched copies of them (``TrainConfig.genre_stretch``), and leaning back to how common
each genre is (``TrainConfig.genre_prior``): the table of the model card's "The music genre
estimator hears other tempi" and "The music genre estimator leans to the waltz".

    .venv/bin/python models/genre_estimators.py

For each form it fits ``sampling.fit_genre_estimator`` as ``livedance train`` does (the music
context of the normalised features, the copies made by ``train.augment.stretch_features``) and
prints: the songs named right leaving one song out over the train and validation songs (each
fit without the song and its copies), how many of those are not waltzes, the held-out songs
(validation and test) named right by the fit on the train split, and the share of the frames
of DANCE_C_6, DANCE_R_6, DANCE_W_14 and DANCE_W_30 named right. The last two forms take the
context over the last 10 s, each frame alike (``ModelConfig.context_window``), the last with
every feature's spread over them (``context_stds``). A song's name is the genre named most over
its frames after the first 10 s. A lean (``genre_prior``) takes the genres' shares of the train
split's songs, as ``livedance train`` does, for every fit (leaving out the one tango would
leave its genre no share). About 20 minutes on two cores.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.eval.harness import load_split  # noqa: E402
from livedance.features import FeatureConfig  # noqa: E402
from livedance.model.sampling import (  # noqa: E402
    CONTEXT_WARMUP,
    context_indices,
    fit_genre_estimator,
    genre_prior_bias,
    genre_probabilities,
    music_context,
)
from livedance.train.augment import stretch_features  # noqa: E402
from livedance.train.loop import compute_norm  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
CONTEXT = 37  # the default's music context (configs/lstm-sa-sampling.toml)
RARER = (0.8, 0.9, 1.1, 1.2)
WINDOW = 250  # frames: the 10-s window of the context's window form (context_window)
FORMS = [  # (name, tempo factors, stretch the waltzes too, genre_prior, context_window, stds)
    ("the training songs", (), False, 0.0, 0, False),
    ("and every song at 0.85, 1.15", (0.85, 1.15), True, 0.0, 0, False),
    ("and every song at 0.85, 0.92, 1.08, 1.15", (0.85, 0.92, 1.08, 1.15), True, 0.0, 0, False),
    ("and every song at 0.8, 0.9, 1.1, 1.2", RARER, True, 0.0, 0, False),
    ("and the non-waltz songs at 0.8, 0.9, 1.1, 1.2 (stop 28's)", RARER, False, 0.0, 0, False),
    ("and the non-waltz songs at 0.85, 0.92, 1.08, 1.15", (0.85, 0.92, 1.08, 1.15), False, 0.0,
     0, False),
    ("stop 28's, genre_prior 0.25 (trained, not chosen)", RARER, False, 0.25, 0, False),
    ("stop 28's, genre_prior 0.5", RARER, False, 0.5, 0, False),
    ("stop 28's, genre_prior 1", RARER, False, 1.0, 0, False),
    ("stop 28's, the context over the last 10 s alike (context_window 250)", RARER, False, 0.0,
     WINDOW, False),
    ("and every feature's spread over them (context_stds; the default)", RARER, False, 0.0,
     WINDOW, True),
]  # fmt: skip
WATCH = ("DANCE_C_6", "DANCE_R_6", "DANCE_W_14", "DANCE_W_30")


def normalised_songs() -> tuple:
    """The test split, its normalisation (of the train songs, as ``livedance train``'s) and
    every song by name: (part, genre, normalised features (T, F))."""
    split, _ = load_split(str(DATA), "test")
    norm = compute_norm(split.train, split.train[0].skeleton)
    songs = {}
    for part in ("train", "val", "test"):
        for s in getattr(split, part):
            f = norm.features(s.features)
            songs[s.name] = (part, s.genre, f)
    return split, norm, songs


def main() -> None:
    split, norm, songs = normalised_songs()
    names = FeatureConfig().names
    channels = context_indices(names)
    genres = sorted({s.genre for s in split.train})
    shares = [genres.index(s.genre) for s in split.train]  # the lean's shares, for every fit

    contexts: dict[tuple, dict] = {}  # each context form's plain songs

    def named(est, plain: dict, name: str) -> tuple[str, float]:
        lab = genre_probabilities(plain[name][CONTEXT_WARMUP:], *est).argmax(1)
        right = float(np.mean(lab == genres.index(songs[name][1])))
        return genres[int(np.bincount(lab, minlength=len(genres)).argmax())], right

    print("| the estimator fit on | leave one song out (35) | non-waltz of those (11) | "
          "held-out right (12) | " + " / ".join(w[6:] for w in WATCH) + " |")  # fmt: skip
    print("|---|---:|---:|---:|---|")
    for label, rates, waltz, lean, window, stds in FORMS:

        def context(f: np.ndarray, window: int = window, stds: bool = stds) -> np.ndarray:
            return music_context(f, channels, CONTEXT, True, window, stds)

        if (window, stds) not in contexts:
            contexts[window, stds] = {k: context(v[2]) for k, v in songs.items()}
        plain = contexts[window, stds]
        copies = {
            k: [context(stretch_features(v[2], r, names, norm.feature_mean, norm.feature_std))
                for r in rates] if (waltz or v[1] != "W") and v[0] != "test" else []
            for k, v in songs.items()
        }  # fmt: skip

        def fit(pool: list[str], copies: dict = copies, lean: float = lean, plain: dict = plain):
            xs = [c for k in pool for c in [plain[k], *copies[k]]]
            ys = [genres.index(songs[k][1]) for k in pool for _ in range(1 + len(copies[k]))]
            prior = genre_prior_bias(shares, len(genres), lean) if lean else None
            return fit_genre_estimator(xs, ys, len(genres), prior=prior)

        pool = [k for k, v in songs.items() if v[0] in ("train", "val")]
        loso = {k: named(fit([q for q in pool if q != k]), plain, k)[0] for k in pool}
        ok = [k for k in pool if loso[k] == songs[k][1]]
        est = fit([k for k, v in songs.items() if v[0] == "train"])
        held = [k for k, v in songs.items() if v[0] != "train"]
        right = sum(named(est, plain, k)[0] == songs[k][1] for k in held)
        watch = " / ".join(f"{named(est, plain, w)[1]:.2f}" for w in WATCH)
        print(f"| {label} | {len(ok)} | {sum(songs[k][1] != 'W' for k in ok)} | {right} | "
              f"{watch} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
