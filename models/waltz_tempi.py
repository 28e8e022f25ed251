"""Which tempi the music genre estimator hears a waltz at: fit as ``livedance train`` fits it
(``configs/lstm-sa-sampling.toml``), with the waltzes' songs left as they are (stop 40's form) or
also heard at other tempi (``TrainConfig.genre_stretch_all``, stop 41's): the table of the
model card's "A waltz at any tempo (stop 41)".

    .venv/bin/python models/waltz_tempi.py [--data DIR]

Each form is the config's estimator fit (the training songs, the rarer genres' copies at
``genre_stretch``, streams started fresh every ``genre_fresh_starts`` seconds with their copies),
plus, for the waltzes (the commonest genre), copies of their songs at the form's tempi, or the
pool ``genre_stretch_all`` makes (every song's copies and every fresh start's, at
``genre_stretch``). Each held-out song's audio (validation and test) is played 0.8, 1 and
1.25 times as fast at its pitch through the streaming extractor at the live hop, as a
microphone's (``tempo_study.heard_at``), and the study prints, per form, the share of each song's
frames after its first 10 s that the estimator names right; their mean over the 8 waltzes and
over the 4 others, with how many are named right on most of their frames; and the share of the
first 1-10 s of streams started fresh every 20 s within the held-out songs named right (the
eval's line). The first form's estimator is the one stop 40's checkpoint holds, and the third the
one stop 41's holds, bit for bit (the pools are built as ``livedance train`` builds them).
About 5 minutes on two cores.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "models"))

from tempo_study import heard_at  # noqa: E402

from livedance.cli.main import Parser, run_study  # noqa: E402
from livedance.eval.harness import load_split  # noqa: E402
from livedance.eval.sampled import FRESH_EVERY_S  # noqa: E402
from livedance.features import FeatureConfig  # noqa: E402
from livedance.model.poses import pose_channel_names  # noqa: E402
from livedance.model.sampling import (  # noqa: E402
    CONTEXT_WARMUP,
    context_indices,
    genre_probabilities,
    music_context,
)
from livedance.train import loop  # noqa: E402
from livedance.train.augment import fresh_starts  # noqa: E402
from livedance.train.config import load_config  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
CONFIG = ROOT / "configs" / "lstm-sa-sampling.toml"
SPEEDS = (1.0, 0.8, 1.25)
ALL = "all"  # a form that is ``livedance train``'s pool with ``genre_stretch_all``
FORMS = [  # (name, the waltzes' songs' tempi, or ALL)
    ("the waltzes as they are (stop 40)", ()),
    ("the waltzes' songs at 0.8, 0.9, 1.1, 1.2 too", (0.8, 0.9, 1.1, 1.2)),
    ("... and their fresh starts (genre_stretch_all: stop 41)", ALL),
    ("the waltzes' songs at 0.9, 1.1, 1.2, 1.25 too", (0.9, 1.1, 1.2, 1.25)),
    ("the waltzes' songs at 0.8, 0.9, 1.1, 1.2, 1.25 too", (0.8, 0.9, 1.1, 1.2, 1.25)),
    ("the waltzes' songs at 1.1, 1.2, 1.25 too", (1.1, 1.2, 1.25)),
    ("the waltzes' songs at 1.2, 1.3 too", (1.2, 1.3)),
]
WALTZ = "W"


class Pools:
    """The training songs' music contexts the estimator is fit on, as ``livedance train`` builds
    them: the config's, with the commonest genre's songs as they are (stop 40's form) or
    stretched too (``genre_stretch_all``), and the waltzes' songs' copies at other tempi."""

    def __init__(self, data: str) -> None:
        run = load_config(CONFIG)
        self.cfg = run.train
        self.split, self.test = load_split(data, "test")
        self.train = list(self.split.train)
        skeleton = self.train[0].skeleton
        self.fc = FeatureConfig()
        self.mc = run.model_config(self.fc.dim, len(pose_channel_names(skeleton)), None)
        grounded = loop.grounded(self.train) if self.cfg.ground_data else self.train
        self.norm = loop.compute_norm(grounded, skeleton)
        self.tr = loop.prepare(grounded, self.norm, skeleton, *self.mc.context_form)
        self.names = sorted({d.genre for d in self.tr})
        self.genre_of = [self.names.index(d.genre) for d in self.tr]
        self.base = self.pool(every_genre=False)

    def normalised(self, raw: np.ndarray) -> np.ndarray:
        """Raw features (T, F) normalised as the training songs' (float32)."""
        return self.norm.features(raw)

    def pool(self, every_genre: bool) -> list[tuple[np.ndarray, str]]:
        """``livedance train``'s pool (``loop.estimator_pool``), every genre's copies or not."""
        return loop.estimator_pool(
            self.tr, self.train, self.cfg, self.norm, self.mc, every_genre=every_genre
        )

    def fit(self, rates) -> tuple:
        """The estimator (w, b, mean, std) of a form (``FORMS``' tempi, or ``ALL``), fit as
        ``livedance train`` fits it (``loop.fit_estimator``)."""
        if rates == ALL:
            pool = self.pool(every_genre=True)
        else:
            F = self.mc.n_features
            pool = self.base + [
                c
                for d in self.tr
                if d.genre == WALTZ
                for c in loop.contexts_and_copies(
                    d.features[:, :F].numpy(), WALTZ, rates, self.norm, self.mc, plain=False
                )
            ]
        return loop.fit_estimator(pool, self.genre_of, self.names, self.cfg, self.mc)


def heard(pools: Pools, log=print) -> dict:
    """Each held-out song's normalised features at each of ``SPEEDS`` (name -> speed -> (T, F)),
    and its genre, and its fresh streams' normalised features."""
    out = {}
    for s in list(pools.split.val) + list(pools.test):
        t0 = time.time()
        feats = {}
        for speed in SPEEDS:
            feats[speed] = pools.normalised(heard_at(s.audio_path, speed, pools.fc))
        starts = [
            pools.normalised(raw)
            for raw in fresh_starts(
                s.audio_path, s.audio_start, s.duration, FRESH_EVERY_S, pools.fc
            )
        ]
        out[s.name] = (s.genre, feats, starts)
        log(f"  heard {s.name} at {', '.join(f'{x:g}' for x in SPEEDS)} ({time.time() - t0:.0f} s)")
    return out


def judge(pools: Pools, est: tuple, songs: dict) -> tuple[dict, float]:
    """Per song and speed the share of its frames after the first 10 s named right, and the
    share of the fresh streams' frames from 1 s to 10 s named right."""
    channels = context_indices(pools.fc.names)
    shares, fresh = {}, []
    for name, (genre, feats, starts) in songs.items():
        g = pools.names.index(genre)
        for speed, f in feats.items():
            ctx = music_context(f, channels, *pools.mc.context_form)
            p = genre_probabilities(ctx[CONTEXT_WARMUP:], *est)
            shares[name, speed] = float(np.mean(p.argmax(1) == g))
        for f in starts:
            p = genre_probabilities(music_context(f, channels, *pools.mc.context_form), *est)
            fresh.append(float(np.mean(p.argmax(1)[int(pools.split.train[0].fps) :] == g)))
    return shares, float(np.mean(fresh)) if fresh else float("nan")


def study(data: str, log=print) -> list[dict]:
    t0 = time.time()
    pools = Pools(data)
    log(f"pools built ({time.time() - t0:.0f} s)")
    songs = heard(pools, log)
    rows = []
    for name, rates in FORMS:
        est = pools.fit(rates)
        shares, first = judge(pools, est, songs)
        row = {"form": name, "fresh": first}
        for speed in SPEEDS:
            for kind, pick in (("waltzes", lambda g: g == WALTZ), ("others", lambda g: g != WALTZ)):
                v = [shares[n, speed] for n, (g, _, _) in songs.items() if pick(g)]
                row[kind, speed] = (float(np.mean(v)), sum(x > 0.5 for x in v), len(v))
        rows.append(row)
        log(f"\n{name}:")
        for n in songs:
            log(f"  {n:12s} " + " ".join(f"{shares[n, sp]:5.2f}" for sp in SPEEDS))
    log("\n| form | " + " | ".join(
        f"{kind} at {sp:g}" for sp in SPEEDS for kind in ("waltzes", "others")
    ) + " | fresh streams' 1-10 s |")  # fmt: skip
    log("|---|" + "---:|" * (2 * len(SPEEDS) + 1))
    for row in rows:
        cells = []
        for sp in SPEEDS:
            for kind in ("waltzes", "others"):
                m, k, n = row[kind, sp]
                cells.append(f"{m:.0%} ({k} of {n})")
        log(f"| {row['form']} | " + " | ".join(cells) + f" | {row['fresh']:.0%} |")
    log(f"\n({time.time() - t0:.0f} s)")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="models/waltz_tempi.py", description=__doc__.split("\n")[0])
    p.add_argument("--data", default=str(DATA))
    args = p.parse_args(argv)
    return run_study(lambda: study(args.data))


if __name__ == "__main__":
    sys.exit(main())
