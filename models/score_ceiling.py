"""What could reach issue 11's scoreRatio a=0.5 of 1.02 on the test split: the model card's
"What the scoreRatio rewards, and why 1.02 is out of reach (stop 27)".

    .venv/bin/python models/score_ceiling.py [CHECKPOINT]

The paper's scoreRatio compares a dance's M1 and M2 curves (the joints' spread and their
displacement, frame by frame) with its own song's real dance and with the other songs' real
dances. Four measurements, on the 6 test songs:

1. **Real motion of the right genre**: for each test song, an excerpt of its length from the real
   dance of a training song (of the same genre, of any genre, or a waltz) stands in for the
   generated dance; 20 draws (seeded), the mean, lowest and highest scoreRatio.
2. **Steering the speed envelope**: the checkpoint's dance (default: the shipped model), its pace
   prior's reference pace following an envelope every 5 frames (the piece draws read it): the
   test song's own real dance's mean joint speed smoothed over 1 s, over its mean (an oracle:
   what the ratio gives for knowing the real dancer's envelope), and the envelope predicted from
   the music (measurement 3's fit). Seeds 0-4.
3. **Does the music predict the envelope?** A ridge fit on the training songs, from causal
   averages of the loudness, onset strength, onsets, the first MFCCs and the tempo confidence
   (over 6, 12, 25 and 50 frames, each less its average over 250 frames), to the log of that
   envelope; its correlation on the training songs and on each held-out song, after the first
   10 s.
4. **Does the beat phase predict the real dance's speed within a beat?** Each song's own least
   squares fit of the speed over its 1-s average on three harmonics of the features' beat phase
   and the onset strength: the correlation, the most that any beat-locked motion could share
   with that dance.
5. **Does the bar's phase follow the music?** (stop 35) A waltz's speed repeats once a bar,
   which three harmonics of the beat phase (measurement 4) cannot draw. For each real dance, at
   its own strongest repeat (``pieces.peak_per_minute``: 20-40 per minute for the waltzes,
   10-70 for the others), the phase of its speed and of a music feature (the onset strength,
   the loudness) over windows of 5 s; how steady their difference is over the song (the phase
   locking value: 1 locked, near 1/sqrt(windows) for no relation), against the same dance with
   each other song's music (the control); and whether the songs agree on where in the bar the
   dancer is when the music is (the resultant length of the songs' mean phase differences: 1
   the same offset in every song, near 1/sqrt(songs) for none).

About 40 s on two cores.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.eval import metrics  # noqa: E402
from livedance.eval.harness import load_split  # noqa: E402
from livedance.features import FeatureConfig  # noqa: E402
from livedance.model import pieces  # noqa: E402
from livedance.model.dancer import load_dancer  # noqa: E402
from livedance.model.sampling import CONTEXT_WARMUP  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
MODEL = ROOT / "models" / "lstm-sa-sampling-dwm23.pt"
NAMES = list(FeatureConfig().names)
MUSIC = ("log_rms", "onset_strength", "onset", "mfcc_0", "mfcc_1", "mfcc_2", "tempo_confidence")
TAUS = (6, 12, 25, 50)  # frames of the causal averages
LONG_TAU = 250  # frames of the average each is taken from
ENVELOPE_S = 1.0  # the envelope's Gaussian sigma, seconds
RIDGE = 100.0
DRAWS = 20
SEEDS = range(5)
CHUNK = 5  # frames between changes of the pace reference
LOCK_WINDOW = 125  # frames of each window of measurement 5
LOCK_FEATURES = ("onset_strength", "log_rms")


def ema(x: np.ndarray, tau: float) -> np.ndarray:
    """Causal exponential average of ``x`` (T,) with a time constant of ``tau`` frames."""
    a = np.exp(-1.0 / tau)
    out, m = np.empty(len(x)), float(x[0])
    for i, v in enumerate(x):
        m = a * m + (1.0 - a) * float(v)
        out[i] = m
    return out


def music_design(features: np.ndarray) -> np.ndarray:
    """(T, len(MUSIC) * len(TAUS)): the causal averages of measurement 3."""
    cols = []
    for name in MUSIC:
        x = np.asarray(features[:, NAMES.index(name)], np.float64)
        long = ema(x, LONG_TAU)
        cols += [ema(x, tau) - long for tau in TAUS]
    return np.stack(cols, axis=1)


def envelope(poses: np.ndarray, fps: float) -> np.ndarray:
    """The real dance's mean joint speed smoothed over ``ENVELOPE_S``, over its mean (T,)."""
    env = metrics.gaussian_smooth(metrics.joint_speed(poses, fps), ENVELOPE_S * fps)
    return env / env.mean()


class EnvelopeFit:
    """Measurement 3's ridge fit: causal music -> the log envelope."""

    def __init__(self, seqs) -> None:
        x = np.concatenate([music_design(s.features)[CONTEXT_WARMUP:] for s in seqs])
        y = np.concatenate([np.log(envelope(s.poses, s.fps))[CONTEXT_WARMUP:] for s in seqs])
        self.mean, self.std = x.mean(0), x.std(0) + 1e-9
        a = self._rows(x)
        self.w = np.linalg.solve(a.T @ a + RIDGE * np.eye(a.shape[1]), a.T @ y)
        self.train_r = float(np.corrcoef(a @ self.w, y)[0, 1])

    def _rows(self, x: np.ndarray) -> np.ndarray:
        return np.c_[(x - self.mean) / self.std, np.ones(len(x))]

    def predict(self, features: np.ndarray) -> np.ndarray:
        """The predicted envelope (T,), over its mean."""
        env = np.exp(self._rows(music_design(features)) @ self.w)
        return env / env.mean()

    def r(self, seq) -> float:
        n = min(len(seq.features), len(seq.poses))
        p = self.predict(seq.features[:n])[CONTEXT_WARMUP:]
        return float(np.corrcoef(p, envelope(seq.poses[:n], seq.fps)[CONTEXT_WARMUP:])[0, 1])


def ratio(dances: list[np.ndarray], test) -> tuple[float, float]:
    """scoreRatio a=0.5 and M2 of one dance per test song."""
    table = metrics.score_table(dances, [s.poses for s in test])
    return table["a=0.5"].ratio, table["M2"].ratio


def real_controls(train, test) -> None:
    rng = np.random.default_rng(0)
    print("1. real motion of a training song in the generated dance's place (20 draws)")
    print("| excerpt from | scoreRatio a=0.5: mean (lowest-highest) | M2 |")
    print("|---|---|---:|")
    for label, pick in (
        ("a training song of the same genre", lambda s: [t for t in train if t.genre == s.genre]),
        ("any training song", lambda s: list(train)),
        ("a training waltz", lambda s: [t for t in train if t.genre == "W"]),
    ):
        rows = []
        for _ in range(DRAWS):
            dances = []
            for s in test:
                pool = pick(s)
                t = pool[int(rng.integers(len(pool)))]
                reps = -(-len(s.poses) // len(t.poses))
                p = np.concatenate([t.poses] * reps) if reps > 1 else t.poses
                start = int(rng.integers(0, len(p) - len(s.poses) + 1))
                dances.append(p[start : start + len(s.poses)])
            rows.append(ratio(dances, test))
        r = np.array(rows)
        print(f"| {label} | {r[:, 0].mean():.4f} ({r[:, 0].min():.4f}-{r[:, 0].max():.4f}) "
              f"| {r[:, 1].mean():.4f} |")  # fmt: skip


def steered(dancer, seq, seed: int, env: np.ndarray | None, weight: float, band: float):
    """The dance of ``seq``'s music with the pace prior's reference following ``env`` (the
    reference of every genre too, where the model has one per genre: ``piece_pace_genre``)."""
    fast = dancer.fast
    ref, w0, b0 = float(fast.pace_ref[0]), fast.piece_pace_w, fast.pace_band
    targets = fast.pace_targets.copy()
    fast.piece_pace_w, fast.pace_band = weight, band
    dancer.reset(seed)
    out = []
    try:
        for t in range(0, len(seq.features), CHUNK):
            if env is not None:
                fast.pace_ref[0] = np.float32(ref * env[min(t, len(env) - 1)])
                fast.pace_targets[:] = fast.pace_ref[0]
            out.append(dancer.run(seq.features[t : t + CHUNK])[0])
    finally:
        fast.pace_ref[0], fast.piece_pace_w, fast.pace_band = ref, w0, b0
        fast.pace_targets[:] = targets
    return np.concatenate(out)


def steering(model: Path, fit: EnvelopeFit, test) -> None:
    dancer = load_dancer(model)
    if dancer.fast is None or not dancer.fast.piece_pace_w:
        raise SystemExit(f"{model}: steering needs a compiled step with a pace prior")
    w, band = dancer.fast.piece_pace_w, dancer.fast.pace_band
    print(f"\n2. the dance of {model.name}, its pace reference steered (seeds 0-{SEEDS[-1]})")
    print("| pace reference | pace prior weight, band | scoreRatio a=0.5: mean (lowest-highest) "
          "| M2 |")  # fmt: skip
    print("|---|---|---|---:|")
    for label, envs, weight, bnd in (
        ("the checkpoint's own (as shipped)", None, w, band),
        ("the real dance's own envelope (oracle)", "own", 20.0, 0.0),
        ("the real dance's own envelope (oracle)", "own", 50.0, 0.0),
        ("the envelope predicted from the music", "music", 20.0, 0.0),
        ("the envelope predicted from the music", "music", 50.0, 0.0),
    ):
        rows = []
        for seed in SEEDS:
            dances = []
            for s in test:
                env = None
                if envs == "own":
                    env = envelope(s.poses, s.fps)
                elif envs == "music":
                    env = fit.predict(s.features)
                dances.append(steered(dancer, s, seed, env, weight, bnd))
            rows.append(ratio(dances, test))
        r = np.array(rows)
        print(f"| {label} | {weight:g}, {bnd:g} | {r[:, 0].mean():.4f} "
              f"({r[:, 0].min():.4f}-{r[:, 0].max():.4f}) | {r[:, 1].mean():.4f} |")  # fmt: skip


def beat_lock(seq) -> float:
    n = min(len(seq.features), len(seq.poses))
    f = seq.features[:n]
    ph = np.arctan2(f[:, NAMES.index("beat_phase_sin")], f[:, NAMES.index("beat_phase_cos")])
    cols = [g(k * ph) for k in (1, 2, 3) for g in (np.sin, np.cos)]
    a = np.stack(cols + [f[:, NAMES.index("onset_strength")], np.ones(n)], axis=1)
    sp = metrics.joint_speed(seq.poses[:n], seq.fps)
    y = sp / metrics.gaussian_smooth(sp, seq.fps) - 1.0
    w = np.linalg.lstsq(a, y, rcond=None)[0]
    return float(np.corrcoef(a @ w, y)[0, 1])


def window_phasors(x: np.ndarray, per_minute: float, fps: float) -> np.ndarray:
    """(windows,) complex: ``x``'s Fourier coefficient at ``per_minute`` over each window of
    ``LOCK_WINDOW`` frames (its mean taken off), on one clock from frame 0."""
    x = np.asarray(x, np.float64)
    clock = np.exp(-2j * np.pi * per_minute / 60.0 * np.arange(len(x)) / fps)
    w = LOCK_WINDOW
    return np.array(
        [np.sum((x[a : a + w] - x[a : a + w].mean()) * clock[a : a + w])
         for a in range(0, len(x) - w + 1, w)]
    )  # fmt: skip


def mean_difference(a: np.ndarray, b: np.ndarray) -> complex:
    """The mean unit phasor of the phase differences of two series of phasors over their common
    windows: its length is their phase locking value, its angle their mean offset."""
    n = min(len(a), len(b))
    return complex(np.mean(np.exp(1j * np.angle(a[:n] * np.conj(b[:n])))))


def locking(a: np.ndarray, b: np.ndarray) -> float:
    """The phase locking value of two series of phasors over their common windows."""
    return abs(mean_difference(a, b))


def bar_lock(seqs) -> dict[str, tuple[float, float, int, float]]:
    """Measurement 5: per music feature, the mean locking value of each dance with its own
    song's music and with the other songs' (the control), on how many dances the own is the
    higher, and the resultant length of the songs' mean phase differences."""
    speed = [metrics.joint_speed(s.poses, s.fps) for s in seqs]
    repeat = [
        pieces.peak_per_minute(
            v, s.fps, *(pieces.WALTZ_BAR if s.genre == "W" else pieces.ANY_REPEAT)
        )
        for v, s in zip(speed, seqs)
    ]
    out = {}
    for name in LOCK_FEATURES:
        music = [s.features[: len(s.poses), NAMES.index(name)] for s in seqs]
        own, other, offsets = [], [], []
        for i, s in enumerate(seqs):
            dance = window_phasors(speed[i], repeat[i], s.fps)
            z = mean_difference(dance, window_phasors(music[i], repeat[i], s.fps))
            own.append(abs(z))
            offsets.append(np.angle(z))
            other.append(np.mean([locking(dance, window_phasors(m, repeat[i], s.fps))
                                  for j, m in enumerate(music) if j != i]))  # fmt: skip
        own, other = np.array(own), np.array(other)
        agree = float(abs(np.mean(np.exp(1j * np.array(offsets)))))
        out[name] = (float(own.mean()), float(other.mean()), int((own > other).sum()), agree)
    return out


def main() -> None:
    model = Path(sys.argv[1]) if len(sys.argv) > 1 else MODEL
    split, test = load_split(str(DATA), "test")
    train, val = list(split.train), list(split.val)
    real_controls(train, test)
    fit = EnvelopeFit(train)
    steering(model, fit, test)
    print("\n3. the music's causal averages -> the real dance's log envelope (ridge, train split)")
    print(f"training songs: r {fit.train_r:.3f}")
    for label, seqs in (("test", test), ("validation", val)):
        rs = [fit.r(s) for s in seqs]
        cells = ", ".join(f"{s.name} {r:+.2f}" for s, r in zip(seqs, rs))
        print(f"{label} songs: mean r {np.mean(rs):+.3f} ({cells})")
    print("\n4. each real dance's speed within a beat, fit on its own beat phase")
    for label, seqs in (("training", train), ("held-out", list(test) + val)):
        rs = np.array([beat_lock(s) for s in seqs])
        print(f"{label} songs: r median {np.median(rs):.3f}, highest {rs.max():.3f}")
    seqs = train + list(test) + val
    print(f"\n5. each real dance's bar against its own song's music (phase locking over "
          f"{LOCK_WINDOW / seqs[0].fps:g}-s windows, all {len(seqs)} songs)")  # fmt: skip
    for name, (own, other, wins, agree) in bar_lock(seqs).items():
        print(f"{name}: own song {own:.3f}, other songs {other:.3f}; own higher on {wins} of "
              f"{len(seqs)}; the songs' offsets agree {agree:.3f} (none: about "
              f"{1 / np.sqrt(len(seqs)):.2f})")  # fmt: skip


if __name__ == "__main__":
    main()
