"""Judge a candidate sampling model quickly, as the model card's runs (E1-E30, F1-F16) were
judged.

    .venv/bin/python models/judge.py CHECKPOINT [TEMPERATURE [SEED]]

Prints, with the library's own measurements (seed 0 unless SEED is given): the motion genre classifier's label of the
generated dance of each of the 12 held-out songs (validation then test; trained on the train
split's real dances), each song's mean joint speed against its real dance's and its lowest 10-s
window (a song the network falls still on), the strongest repeat of each song's joint speed (a
loop of the network's own shows as the same lag on every song), the metre per genre that the
classifier reads (the spread of the joint speed and its autocorrelation), where the power of the
joint velocities lies on the first test song (a tremble shows at 5-8 Hz), the test split's FID_k,
FID_g, speed, jerk, diversity, scoreRatios and beat alignment, the genre-switch delays of the
held-out chains, and the 10-s windows of one 10-minute chain of the test songs (from the first)
against the training dances' mean joint speed. ``livedance eval --model`` gives the full report;
this is the short one for comparing training runs.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.eval import genre as G  # noqa: E402
from livedance.eval.harness import build_reference, evaluate_dances, load_split  # noqa: E402
from livedance.eval.metrics import joint_speed  # noqa: E402
from livedance.model.dancer import load_dancer  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
FPS = 25.0
STILL = 0.3  # a song's lowest 10-s window below this share of the real speed: it stills


def velocity_power(poses: np.ndarray, bands) -> list[float]:
    """Share of the frame-to-frame velocity's power (all joint coordinates, the whole dance) in
    each frequency band (Hz)."""
    v = np.diff(poses, axis=0).reshape(len(poses) - 1, -1)
    power = np.abs(np.fft.rfft(v - v.mean(0), axis=0)) ** 2
    freq = np.fft.rfftfreq(len(v), 1.0 / FPS)
    return [float(power[(freq >= lo) & (freq < hi)].sum() / power.sum()) for lo, hi in bands]


def lowest_window(generated: np.ndarray, real: np.ndarray, seconds: float = 10.0) -> float:
    """The lowest ratio of generated to real mean joint speed over the song's 10-s windows: a
    network that falls into stillness on a song (and stays there) shows a few hundredths."""
    g, r = joint_speed(generated, FPS), joint_speed(real, FPS)
    w = int(seconds * FPS)
    n = max(1, len(g) // w)
    return float(
        min(g[k * w : (k + 1) * w].mean() / r[k * w : (k + 1) * w].mean() for k in range(n))
    )


def loop_peak(poses: np.ndarray, skeleton) -> tuple[int, float]:
    """The strongest repeat of the mean joint speed (lag in frames, autocorrelation) at lags of
    10-75 frames, averaged over the classifier's 10-s windows: a dance that runs on a loop of
    its own shows 0.8 at the same lag on every song, a real dance at most 0.5."""
    feats, _ = G.windows(poses, skeleton, FPS)
    ac = feats[:, -G.MAX_LAG :].mean(0)
    lag = int(np.argmax(ac[9:])) + 10
    return lag, float(ac[lag - 1])


METRE_LAGS = (5, 10, 30)  # lags (frames) of the metre line


def metre(dances, skeleton) -> tuple[float, np.ndarray]:
    """What the classifier reads of the metre, over every 10-s window of some dances: the
    spread of the mean joint speed (m/s; a waltz's rises and falls with its bars) and its
    autocorrelation at ``METRE_LAGS`` (a level waltz-like speed with a flickering pace reads as
    no waltz)."""
    feats = np.concatenate([G.windows(x, skeleton, FPS)[0] for x in dances])
    ac = feats[:, -G.MAX_LAG :].mean(0)  # the autocorrelation ends every window's features
    spread = np.exp(feats[:, 1].mean())  # the second feature: log spread of the mean speed
    return float(spread), ac[np.array(METRE_LAGS) - 1]


def main() -> None:
    t0 = time.time()
    path = sys.argv[1]
    temperature = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    split, test = load_split(str(DATA), "test")
    held = list(split.val) + list(split.test)
    dancer = load_dancer(path)
    dancer.temperature = temperature

    def gen(features: np.ndarray) -> np.ndarray:
        return dancer.generate(features, seed=seed)[0]

    train = split.train
    clf = G.fit([s.poses for s in train], [s.genre for s in train], train[0].skeleton, FPS)
    dances = [gen(s.features) for s in held]
    labels = G.classify_dances(clf, dances)
    right = sum(a == s.genre for a, s in zip(labels, held))
    named = " ".join(f"{s.name.removeprefix('DANCE_')}:{g[0]}" for s, g in zip(held, labels))
    print(f"genre {right}/{len(held)}: {named}")
    ratios = [
        joint_speed(x, FPS).mean() / joint_speed(s.poses, FPS).mean() for x, s in zip(dances, held)
    ]
    print("speed x per song:", " ".join(f"{r:.2f}" for r in ratios), f"mean {np.mean(ratios):.2f}")
    lows = [lowest_window(x, s.poses) for x, s in zip(dances, held)]
    stills = [s.name.removeprefix("DANCE_") for s, v in zip(held, lows) if v < STILL]
    print("lowest 10-s window x per song:", " ".join(f"{v:.2f}" for v in lows),
          f"| stills (below {STILL:g}x): {len(stills)} {' '.join(stills)}")  # fmt: skip
    peaks = [loop_peak(x, train[0].skeleton) for x in dances]
    real_peaks = [loop_peak(s.poses, train[0].skeleton)[1] for s in held]
    print("speed loop (lag: autocorrelation) per song:",
          " ".join(f"{lag}:{v:.2f}" for lag, v in peaks),
          f"median {np.median([v for _, v in peaks]):.2f}, real median {np.median(real_peaks):.2f}")  # fmt: skip
    sk = train[0].skeleton
    for g in sorted({s.genre for s in held}):
        idx = [i for i, s in enumerate(held) if s.genre == g]
        (gs, ga), (rs, ra) = (
            metre([d[i] for i in idx], sk) for d in (dances, [s.poses for s in held])
        )
        print(f"metre of the {g} songs (speed spread m/s; autocorrelation at lags "
              f"{', '.join(map(str, METRE_LAGS))}): generated {gs:.2f}",
              " ".join(f"{v:+.2f}" for v in ga), f"| real {rs:.2f}",
              " ".join(f"{v:+.2f}" for v in ra))  # fmt: skip
    n_val = len(split.val)
    first = held[n_val]  # the first test song: where the tremble shows in the spectrum
    bands = ((0, 2), (2, 5), (5, 8), (8, 12.6))
    shares = [velocity_power(x, bands) for x in (dances[n_val], first.poses)]
    print(f"velocity power in 0-2/2-5/5-8/8-12.5 Hz on {first.name}: generated "
          f"{' '.join(f'{v:.2f}' for v in shares[0])}, real "
          f"{' '.join(f'{v:.2f}' for v in shares[1])}")  # fmt: skip
    ref = build_reference(train, train[0].skeleton, FPS)
    row = evaluate_dances(dances[n_val:], held[n_val:], ref, dancer.feature_config.names)
    ratio = {k: round(v, 3) for k, v in row.items() if k.startswith("ratio")}
    print(f"test: FID_k {row['FID_k']:.1f} FID_g {row['FID_g']:.1f} speed {row['speed m/s']:.3f} "
          f"jerk {row['jerk m/s3']:.1f} div {row['diversity']:.2f} {ratio} "
          f"beat {row['beat align']:.3f}")  # fmt: skip
    delays = []
    for i, j in G.switch_pairs(held):
        a, b = held[i], held[j]
        poses = gen(np.concatenate([a.features, b.features]))
        delays.append(G.switch_delay(clf, poses, len(a.features) / FPS, b.genre)[0])
    print("switch delays (s):", " ".join(f"{d:.1f}" for d in delays))
    chain = np.concatenate([s.features for s in test] * 3)[: int(600 * FPS)]
    speed = joint_speed(gen(chain), FPS)
    base = np.mean([joint_speed(s.poses, FPS).mean() for s in train])
    w = int(10 * FPS)
    win = np.array([speed[k : k + w].mean() / base for k in range(0, len(speed) - w + 1, w)])
    out = int(((win < 0.5) | (win > 2)).sum())
    print(f"10-min chain: {out} of {len(win)} windows outside 0.5x..2x, min {win.min():.2f} "
          f"median {np.median(win):.2f} max {win.max():.2f}")  # fmt: skip
    print(f"{time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
