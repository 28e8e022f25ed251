"""The dance's tempo: how fast the generated waltzes go through their bar, against the real
dances ("The dance's tempo (stop 35)" in models/README.md).

    .venv/bin/python models/tempo_study.py [CHECKPOINT] [--seeds N]

The real waltzes of the data step at one bar (three beats) every 2 s or so: the mean joint speed
peaks at 29-30 per minute, the music's bar at about 88 beats per minute. Four measurements on
the held-out waltzes (the validation and test songs, never trained on), and a fifth on every
waltz of the data, each from the first 10 s on:

1. **The bar's frequency**: the strongest peak of the mean joint speed's spectrum between 20 and
   40 per minute, of the real dance and of the generated dances (the compiled step, as live; the
   median over the seeds).
2. **The pieces keep it**: each real held-out waltz rebuilt from the codebook, as a stream plays
   pieces: at every tenth frame the cluster its own labels name (``DanceModel.piece_labels``),
   played by ``DanceModel._play`` (the member nearest the pose and its change, joined and faded).
3. **Where the draws lose it**: every codebook row is a real window of a training dance. Its bar
   phase (the source dance's speed filtered about its own bar frequency) at the row's first and
   last frames says where in the bar it starts and ends. At each draw of a generated waltz, the
   slip is the drawn row's starting phase less the phase where the row danced before ended, in
   frames of a 51-frame bar: 0 for a row that goes on as its source went on, negative for one
   that goes back in the bar. A slip of -1 frame a draw (a draw every 10 frames) is a bar 10%
   slow.
4. **Music played faster or slower**: the held-out waltzes' features played 0.8 and 1.25 times as
   fast (``train.augment.stretch_features``); the generated bar frequency against that at 1, from
   10 s in and from 30 s in (when the tempo clock, ``livedance.model.clock``, can first have
   read the rate: three readings of 20 s, 5 s apart), and the share of the frames on which the
   clock steps the model at another rate than 1.
6. **The music itself played faster or slower** (the held-out waltzes' whole audio files, seed
   0): each song's audio played 0.8, 1 and 1.25 times as fast at its pitch
   (``audio.stretch.tempo_changed``, libavfilter's atempo, as a DJ's tempo control), then
   through the streaming feature extractor at the live hop, as a microphone's music: the share
   of the frames on which the tempo clock steps the model off 1 and its median rate there, and
   the generated bar from 30 s in against that at 1.
7. **Every song, whole** (``--every-song``, seed 0, about four minutes): every song of the data,
   its whole audio file through the streaming extractor at its own tempo, and every waltz's
   also at 0.8 and 1.25 times as fast: on how many songs the tempo clock steps the model off 1,
   on what share of their frames and at what rate. The training songs are among them (their
   music made the clock's tables; the motion excerpts, 40 s to 1.5 minutes, are a part of each
   song): a wrong rate at a song's own tempo is a lock a listener would see.
8. **The rate set by hand** (``--tempo-rate``, ``Dancer.fixed_tempo``; seed 0): each held-out
   song's audio (the waltzes' and the others') played 0.8 and 1.25 times as fast through the
   live extractor, as in 6, danced with the tempo clock as it reads and with the rate set to the
   speed played, from the first frame: the generated bar (waltzes) and mean joint speed from
   10 s in against the song's at its own tempo, and the share of those frames on which the
   steady genre reading names the song's genre. The network hears the music through the
   internal steps, so at the rate set a fast waltz sounds to the music genre estimator as the
   training waltzes do.
9. **The model's own pace** (the training waltzes, whose music and dances made the model): the
   generated bar from 10 s in over the real dance's, the median over the songs of the seeds'
   median, with the model stepped at the clock's rate alone (``ModelConfig.tempo_gain`` 1) and
   with the checkpoint's gain; one over the first is the gain that makes the model's bar its
   training dancers' (``configs/lstm-sa-sampling.toml``'s ``tempo_gain``).
5. **Can the music tell the bar?** (every waltz of the data, no model): the strongest repeat of
   a music feature (the loudness, ``log_rms``, and the onset strength) between 20 and 40 per
   minute, over the song from 10 s in and over 20-s windows every 10 s, against the real
   dance's bar: on how many songs, and in what share of the windows, it is within 3%. A dance
   that follows the music's tempo needs a clock that does.

About three minutes on two cores with three seeds (four more with ``--every-song``). Bad input
gets one ``livedance: error:`` line and exit code 2.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from livedance.audio.decode import load_audio, mixdown  # noqa: E402
from livedance.audio.stretch import tempo_changed  # noqa: E402
from livedance.cli.main import Parser, run_study  # noqa: E402
from livedance.errors import LivedanceError  # noqa: E402
from livedance.eval import metrics  # noqa: E402
from livedance.eval.harness import load_split  # noqa: E402
from livedance.features import FeatureConfig, FeatureExtractor  # noqa: E402
from livedance.model import pieces  # noqa: E402
from livedance.model.checkpoint import load_checkpoint  # noqa: E402
from livedance.model.clock import AGREE, HOP, WINDOW  # noqa: E402
from livedance.model.dancer import load_dancer  # noqa: E402
from livedance.model.pieces import ANY_REPEAT, WALTZ_BAR, window_starts  # noqa: E402
from livedance.model.poses import decode_channels, encode_poses  # noqa: E402
from livedance.train.augment import stretch_features  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "dwm"
MODEL = ROOT / "models" / "lstm-sa-sampling-dwm23.pt"
SKIP = 250  # frames left out at a stream's start (10 s)
BAR_FRAMES = 51.0  # a waltz's bar in frames (88 beats per minute, three beats)
RATES = (0.8, 1.25)
MUSIC_BAR_COLUMNS = ("log_rms", "onset_strength")  # measurement 5's music features
MUSIC_BAR_WINDOW = 500  # frames (20 s), measurement 5's windows, every half window
MUSIC_BAR_TOLERANCE = 0.03
LOCKED = WINDOW + HOP * (AGREE - 1)  # the first frame the tempo clock can follow (30 s)
MIN_LATE = 250  # frames (10 s) from LOCKED on that a song needs for measurement 4's late bar


def peak_per_minute(x: np.ndarray, fps: float, band: tuple[float, float] = WALTZ_BAR) -> float:
    """The strongest repeat of ``x`` within ``band`` (per minute)."""
    return pieces.peak_per_minute(x, fps, *band)


def bar_phase(poses: np.ndarray, fps: float, band: tuple[float, float]) -> np.ndarray:
    """(T,) radians: the phase of a dance's mean joint speed about its strongest repeat in
    ``band`` (``pieces.repeat_phase``)."""
    return pieces.repeat_phase(metrics.joint_speed(poses, fps), fps, band)


def channels(ck, seq) -> tuple[np.ndarray, np.ndarray]:
    """A sequence's pose channels in the checkpoint's normalised units (T, P) and their mask."""
    ch, known = encode_poses(seq.poses, seq.mask, seq.root, ck.skeleton)
    x = ((ch - ck.norm.pose_mean) / ck.norm.pose_std).astype(np.float32)
    x[~known] = 0.0
    return x, known


def row_sources(ck, train) -> np.ndarray:
    """(rows, 2) int64: the training sequence and first frame of the real window each codebook
    row is (the nearest window of ``piece_length + 1`` frames, in the normalised units)."""
    book = np.asarray(ck.weights["piece_book"], np.float32)
    rows, width = book.shape[0], book.shape[1]
    flat = book.reshape(rows, -1)
    ff = (flat * flat).sum(1)
    best, dist = np.zeros(rows, np.int64), np.full(rows, np.inf)
    src = []
    for i, seq in enumerate(train):
        x, known = channels(ck, seq)
        starts = window_starts(known, width - 1)
        src += [(i, int(t)) for t in starts]
        w = x[starts[:, None] + np.arange(width)].reshape(len(starts), -1)
        d = (w * w).sum(1)[:, None] - 2.0 * w @ flat.T + ff[None]
        j = d.argmin(0)
        near = d[j, np.arange(rows)]
        better = near < dist
        best[better], dist[better] = j[better] + len(src) - len(starts), near[better]
    return np.asarray(src, np.int64)[best]


def rebuilt(ck, model, seq) -> np.ndarray:
    """Measurement 2: the joints of ``seq``'s real dance played from the codebook's pieces."""
    import torch

    x, _ = channels(ck, seq)
    truth = torch.from_numpy(x)[None]
    with torch.no_grad():
        labels = model.piece_labels(truth)[0]
        length = model.config.piece_length
        state = model.init_state(1)
        state["prev"] = truth[:, 0]
        frames = [truth[0, 0]]
        for t in range(1, len(x) - length):
            logits = torch.full((1, len(model.piece_book) // model.config.piece_members), -1e9)
            if int(state["piece_at"][0]) == 0:
                logits[0, max(int(labels[t]), 0)] = 0.0
            new = dict(state)
            frames.append(model._play(logits, state["prev"], state, new, 0.0)[0])
            state = new
    y = torch.stack(frames).double().numpy() * ck.norm.pose_std + ck.norm.pose_mean
    return decode_channels(y.astype(np.float32), ck.skeleton)[0]


def danced(dancer, features: np.ndarray, seed: int) -> tuple[np.ndarray, list[int]]:
    """The joints of a stream from ``features`` and the codebook row of each draw."""
    dancer.reset(seed)
    out, drawn = [], []
    for t in range(len(features)):
        out.append(dancer.run(features[t : t + 1])[0])
        if int(dancer.state.piece[1]) == 1:  # a piece began on this frame
            drawn.append(int(dancer.state.piece[0]))
    return np.concatenate(out), drawn


def clocked(dancer, features: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The joints of a stream from ``features`` and the tempo clock's rate at each frame (the
    rate is set at the clock's reading frames, every ``HOP``: a block of them runs at one)."""
    dancer.reset(seed)
    joints, rates = [], []
    for a in range(0, len(features), HOP):
        joints.append(dancer.run(features[a : a + HOP])[0])
        rates += [dancer.tempo_rate] * len(joints[-1])
    return np.concatenate(joints), np.array(rates)


def heard_at(
    path: str | Path, speed: float, config: FeatureConfig, seconds: float | None = None
) -> np.ndarray:
    """Measurement 6: the features (T, F) of the audio file ``path`` (its first ``seconds``, or
    all of it) played ``speed`` times as fast at its pitch, through the streaming extractor at
    the live hop, as a microphone's."""
    x, rate = load_audio(path, duration=seconds)
    mono = mixdown(x)
    if speed != 1.0:
        mono = tempo_changed(mono, rate, speed)
    ex = FeatureExtractor(config, rate)
    block = int(0.2 * rate)
    frames = [ex.push(mono[a : a + block]) for a in range(0, len(mono), block)]
    return np.concatenate(frames + [ex.flush()])


def train_phases(train: list, fps: float) -> tuple[list[np.ndarray], np.ndarray]:
    """Each training dance's bar phase (``bar_phase``: about its bar for a waltz, about its
    strongest repeat otherwise) and which are waltzes: what ``slips`` reads."""
    phases = [bar_phase(s.poses, fps, WALTZ_BAR if s.genre == "W" else ANY_REPEAT) for s in train]
    return phases, np.array([s.genre == "W" for s in train])


def slips(drawn: list[int], sources: np.ndarray, phases: list[np.ndarray], waltz: np.ndarray,
          length: int) -> list[float]:  # fmt: skip
    """Measurement 3: the phase slip (frames of a waltz's bar) of each draw after the first,
    between rows of training waltzes."""
    out = []
    for a, b in zip(drawn[:-1], drawn[1:]):
        (sa, ta), (sb, tb) = sources[a], sources[b]
        if waltz[sa] and waltz[sb]:
            end = phases[sa][min(ta + length, len(phases[sa]) - 1)]
            d = np.angle(np.exp(1j * (phases[sb][tb] - end)))
            out.append(float(d / (2 * np.pi) * BAR_FRAMES))
    return out


def music_bar(seqs: list, column: int, fps: float) -> tuple[int, float]:
    """Measurement 5: on how many of ``seqs`` the strongest repeat of feature ``column`` in the
    waltz's bar band, from 10 s in, is within ``MUSIC_BAR_TOLERANCE`` of the real dance's bar,
    and the share of their 20-s windows (every 10 s) in which it is."""

    def near(x: np.ndarray, bar: float) -> bool:
        return abs(peak_per_minute(x, fps) / bar - 1.0) < MUSIC_BAR_TOLERANCE

    songs, windows = 0, []
    step = MUSIC_BAR_WINDOW // 2
    for s in seqs:
        bar = peak_per_minute(metrics.joint_speed(s.poses, fps)[SKIP:], fps)
        x = np.asarray(s.features[SKIP:, column], np.float64)
        songs += near(x, bar)
        starts = range(0, len(x) - MUSIC_BAR_WINDOW + 1, step)
        windows += [near(x[a : a + MUSIC_BAR_WINDOW], bar) for a in starts]
    return songs, float(np.mean(windows)) if windows else float("nan")


def hand_set(dancer, features: np.ndarray, rate: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Measurement 8: the joints of a stream (seed 0) with the tempo rate set to ``rate`` (None:
    the clock's reading), and each frame's genre heard (its index in ``Dancer.genres``)."""
    dancer.fixed_tempo = rate
    try:
        dancer.reset(0)
        joints, genre = [], []
        for a in range(0, len(features), 25):  # the genre heard once a second
            joints.append(dancer.run(features[a : a + 25])[0])
            genre += [dancer.genre_heard[0]] * len(joints[-1])
    finally:
        dancer.fixed_tempo = None
    return np.concatenate(joints), np.array(genre)


def every_song(dancer, data: str, log=print) -> dict:
    """Measurement 7: {(song, speed): (share of frames off 1, median rate there)} over every
    song's whole audio at its own tempo, and every waltz's at ``RATES`` too (seed 0)."""
    songs = sorted(p for p in Path(data).iterdir() if (p / "audio.mp3").is_file())
    out = {}
    for speed in (1.0, *RATES):
        moved = []
        for song in songs:
            if speed != 1.0 and not song.name.startswith("DANCE_W_"):
                continue
            _, rates = clocked(
                dancer, heard_at(song / "audio.mp3", speed, dancer.feature_config), 0
            )
            off = rates[rates != 1.0]
            out[song.name, speed] = (
                len(off) / len(rates),
                float(np.median(off)) if len(off) else 1.0,
            )
            if len(off):
                moved.append(f"{song.name} {out[song.name, speed][0]:.0%} at {np.median(off):.3f}")
        n = sum(1 for (_, v) in out if v == speed)
        log(f"   {speed:g} times as fast: {len(moved)} of {n} songs off 1 somewhere"
            + (": " + ", ".join(moved) if moved else ""))  # fmt: skip
    return out


def study(model_path: str, data: str, seeds: int, log=print, every: bool = False) -> dict:
    """Every measurement; prints the tables with ``log`` and returns the figures."""
    ck = load_checkpoint(model_path)
    if not ck.config.pieces:
        raise LivedanceError(f"{model_path}: the tempo study reads a piece model's draws")
    split, test = load_split(data, "test")
    train = list(split.train)
    held = [s for s in list(split.val) + list(test) if s.genre == "W"]
    dancer = load_dancer(model_path)
    fps, length = dancer.fps, ck.config.piece_length
    sources = row_sources(ck, train)
    phases, waltz = train_phases(train, fps)
    names = list(FeatureConfig().names)
    flat = np.zeros(len(names)), np.ones(len(names))  # raw features: no normalisation
    rows, slip, stretched = [], [], {r: [] for r in RATES}
    stretched_late, followed = {r: [] for r in RATES}, {r: [] for r in RATES}
    log(
        f"1-2. the held-out waltzes' bar (per minute), seeds 0-{seeds - 1} ({Path(model_path).name})"
    )
    log("| song | real | rebuilt from its pieces (2) | generated: median (each seed) |")
    log("|---|---:|---:|---|")
    for s in held:
        real = peak_per_minute(metrics.joint_speed(s.poses, fps)[SKIP:], fps)
        again = peak_per_minute(metrics.joint_speed(rebuilt(ck, ck.model, s), fps)[SKIP:], fps)
        gen, gen_late = [], []
        for seed in range(seeds):
            joints, drawn = danced(dancer, s.features, seed)
            gen.append(peak_per_minute(metrics.joint_speed(joints, fps)[SKIP:], fps))
            gen_late.append(peak_per_minute(metrics.joint_speed(joints, fps)[LOCKED:], fps))
            slip += slips(drawn[SKIP // length :], sources, phases, waltz, length)
        for rate in RATES:
            f = stretch_features(s.features, rate, names, *flat)
            at, late, clock = [], [], []
            for q in range(seeds):
                joints, rates = clocked(dancer, f, q)
                speed = metrics.joint_speed(joints, fps)
                at.append(peak_per_minute(speed[SKIP:], fps))
                if len(speed) >= LOCKED + MIN_LATE:
                    late.append(peak_per_minute(speed[LOCKED:], fps))
                clock.append(rates)
            stretched[rate].append(np.median(at) / np.median(gen))
            if late:
                stretched_late[rate].append(np.median(late) / np.median(gen_late))
            followed[rate].append(np.concatenate(clock))
        rows.append((real, again, float(np.median(gen))))
        cells = ", ".join(f"{g:.1f}" for g in gen)
        log(f"| {s.name} | {real:.1f} | {again:.1f} | {np.median(gen):.1f} ({cells}) |")
    r = np.array(rows)
    out = {
        "real": r[:, 0],
        "rebuilt_ratio": float(np.median(r[:, 1] / r[:, 0])),
        "generated_ratio": float(np.median(r[:, 2] / r[:, 0])),
        "slip": np.array(slip),
        "stretched": {rate: float(np.median(v)) for rate, v in stretched.items()},
        "stretched_late": {
            r: float(np.median(v)) if v else float("nan") for r, v in stretched_late.items()
        },  # fmt: skip
        "late_songs": {r: len(v) for r, v in stretched_late.items()},
        "followed": {r: np.concatenate(v) for r, v in followed.items()},
    }
    log(f"\nover the real bar: rebuilt {out['rebuilt_ratio']:.3f}, generated "
        f"{out['generated_ratio']:.3f} (medians over the songs)")  # fmt: skip
    sl = out["slip"]
    hist = np.histogram(sl, bins=np.arange(-26, 27, 4))[0]
    log(f"\n3. the phase slip at {len(sl)} draws between training waltzes' rows: mean "
        f"{sl.mean():+.2f} frames, median {np.median(sl):+.2f}; within 2 frames "
        f"{np.mean(np.abs(sl) < 2):.2f}; behind by 2-6 frames {np.mean((sl >= -6) & (sl < -2)):.2f}"
        f", ahead by 2-6 {np.mean((sl >= 2) & (sl < 6)):.2f}")  # fmt: skip
    log("   histogram, 4-frame bins from -26: " + " ".join(str(int(h)) for h in hist))
    log("\n4. the music played faster or slower: the generated bar against that at 1 (median), "
        f"from 10 s in and from {LOCKED / fps:.0f} s in (the songs that long), and the frames "
        "on which the tempo clock steps the model at another rate than 1")  # fmt: skip
    for rate, v in out["stretched"].items():
        on = out["followed"][rate]
        moved = on[on != 1.0]
        at = f" at {np.median(moved):.3f} (median)" if len(moved) else ""
        log(f"   {rate:g} times as fast: {v:.3f}; from {LOCKED / fps:.0f} s "
            f"{out['stretched_late'][rate]:.3f} ({out['late_songs'][rate]} of {len(held)} songs);"
            f" the clock off 1 on {len(moved) / max(len(on), 1):.0%} of the frames{at} "
            f"(a dance that follows: {rate:g})")  # fmt: skip
    log("\n6. the music itself played faster or slower (each held-out waltz's audio file, seed 0, "
        "through the live extractor): the frames the clock steps off 1 (its median rate there), "
        f"and the generated bar from {LOCKED / fps:.0f} s in against that at 1")  # fmt: skip
    out["heard"], audio = {}, {}
    for s in held:
        cells, bar1 = [], None
        for speed in (1.0, *RATES):
            feats = heard_at(Path(data) / s.name / "audio.mp3", speed, dancer.feature_config)
            audio[s.name, speed] = feats
            joints, rates = clocked(dancer, feats, 0)
            bar = peak_per_minute(metrics.joint_speed(joints, fps)[LOCKED:], fps)
            bar1 = bar if speed == 1.0 else bar1
            moved = rates[rates != 1.0]
            out["heard"][s.name, speed] = (len(moved) / len(rates), bar / bar1)
            at = f" at {np.median(moved):.3f}" if len(moved) else ""
            cells.append(f"{speed:g}: {len(moved) / len(rates):.0%}{at}, bar {bar / bar1:.2f}")
        log(f"   {s.name}: " + "; ".join(cells))
    others = [s for s in list(split.val) + list(test) if s.genre != "W"]
    groups = {f"the {len(held)} waltzes": held, f"the {len(others)} others": others}
    out["hand_set"] = hand_set_table(dancer, groups, audio, data, log)
    out["own_pace"] = own_pace_table(dancer, [s for s in train if s.genre == "W"], seeds, log)
    if every:
        log("\n7. every song's whole audio (seed 0, through the live extractor), every waltz's "
            "also played faster or slower: the songs on which the tempo clock steps off 1, the "
            "share of their frames and the median rate there")  # fmt: skip
        out["every_song"] = every_song(dancer, data, log)
    waltzes = [s for s in train + list(split.val) + list(test) if s.genre == "W"]
    log(f"\n5. can the music tell the bar? the strongest repeat of a music feature in the bar band "
        f"against the real dance's bar, within {MUSIC_BAR_TOLERANCE:.0%}, over all "
        f"{len(waltzes)} waltzes")  # fmt: skip
    out["music_bar"] = {}
    for name in MUSIC_BAR_COLUMNS:
        songs, share = music_bar(waltzes, names.index(name), fps)
        out["music_bar"][name] = (songs, share)
        log(f"   {name}: the whole song on {songs} of {len(waltzes)}; "
            f"{share:.0%} of the 20-s windows")  # fmt: skip
    return out


def own_pace(dancer, seqs: list, seeds: int, gain: float) -> float:
    """Measurement 9: the median over ``seqs`` (waltzes) of the generated bar from 10 s in
    (the median over seeds 0 .. ``seeds`` - 1) over the real dance's, with the model's
    ``tempo_gain`` at ``gain`` (the checkpoint's is put back)."""
    cfg = dancer.config
    kept, cfg.tempo_gain = cfg.tempo_gain, gain
    try:
        ratios = []
        for s in seqs:
            real = peak_per_minute(metrics.joint_speed(s.poses, s.fps)[SKIP:], s.fps)
            bars = [
                peak_per_minute(metrics.joint_speed(clocked(dancer, s.features, q)[0], s.fps)[SKIP:], s.fps)
                for q in range(seeds)
            ]  # fmt: skip
            ratios.append(float(np.median(bars)) / real)
    finally:
        cfg.tempo_gain = kept
    return float(np.median(ratios))


def own_pace_table(dancer, waltzes: list, seeds: int, log=print) -> dict:
    """Measurement 9 on the training ``waltzes``: the model's bar over its dancers', at the
    clock's rate alone and with the checkpoint's gain, and the gain that would make it theirs."""
    alone = own_pace(dancer, waltzes, seeds, 1.0)
    gain = float(dancer.config.tempo_gain)
    with_gain = own_pace(dancer, waltzes, seeds, gain) if gain != 1.0 else alone
    log(f"\n9. the model's own pace: the generated bar over the real one on the {len(waltzes)} "
        f"training waltzes (medians, seeds 0-{seeds - 1}): {alone:.3f} at the clock's rate "
        f"alone, {with_gain:.3f} with the checkpoint's tempo_gain {gain:.3f}; the gain that "
        f"makes it theirs: {1.0 / alone:.3f}")  # fmt: skip
    return {"alone": alone, "gain": gain, "with_gain": with_gain, "suggested": 1.0 / alone}


def hand_set_table(dancer, groups: dict, audio: dict, data: str, log=print) -> dict:
    """Measurement 8 over ``groups`` (a name: held-out songs; ``audio``: measurement 6's features
    by (song, speed), the others' made here): per group and speed, with the clock and with the
    rate set, the medians over the songs of the bar (the waltz's band; waltzes only) and the
    mean joint speed against the song's at its own tempo, and the mean share of the frames
    heard as the song's own genre, all from 10 s in."""
    fps = dancer.fps
    log("\n8. the rate set by hand (--tempo-rate, seed 0; the audio through the live extractor as "
        "in 6): the generated bar (waltzes) and mean joint speed from 10 s in against the song's "
        "at its own tempo (medians over the songs), and the frames heard as the song's genre "
        "(their mean)")  # fmt: skip
    log("| songs | played | the tempo clock: bar | speed | heard in its genre | the rate set: bar "
        "| speed | heard in its genre |")  # fmt: skip
    log("|---|---|---:|---:|---:|---:|---:|---:|")
    out = {}
    for group, songs in groups.items():
        for s in songs:
            for speed in (1.0, *RATES):
                if (s.name, speed) not in audio:
                    path = Path(data) / s.name / "audio.mp3"
                    audio[s.name, speed] = heard_at(path, speed, dancer.feature_config)
        at_own = {}  # each song's joint speed at its own tempo, danced once
        for s in songs:
            j1, _ = hand_set(dancer, audio[s.name, 1.0], None)
            at_own[s.name] = metrics.joint_speed(j1, fps)[SKIP:]
        for speed in RATES:
            cells = {"clock": [], "set": []}
            for s in songs:
                own, v1 = dancer.genres.index(s.genre), at_own[s.name]
                for form, rate in (("clock", None), ("set", speed)):
                    joints, genre = hand_set(dancer, audio[s.name, speed], rate)
                    v = metrics.joint_speed(joints, fps)[SKIP:]
                    bar = peak_per_minute(v, fps) / peak_per_minute(v1, fps)
                    cells[form].append((bar, v.mean() / v1.mean(), np.mean(genre[SKIP:] == own)))
            waltzes = all(s.genre == "W" for s in songs)
            out[group, speed] = {
                k: (float(np.median([c[0] for c in v])) if waltzes else float("nan"),
                    float(np.median([c[1] for c in v])), float(np.mean([c[2] for c in v])))
                for k, v in cells.items()
            }  # fmt: skip
            row = " | ".join(
                f"{'-' if np.isnan(b) else f'{b:.3f}'} | {v:.3f} | {w:.0%}"
                for b, v, w in out[group, speed].values()
            )
            log(f"| {group} | {speed:g} times as fast | {row} |")
    return out


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="models/tempo_study.py", description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", nargs="?", default=str(MODEL))
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--data", default=str(DATA))
    p.add_argument(
        "--every-song", action="store_true", help="measurement 7 too (four minutes more)"
    )
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error(f"--seeds {args.seeds}: give at least 1")
    return run_study(lambda: study(args.checkpoint, args.data, args.seeds, every=args.every_song))


if __name__ == "__main__":
    sys.exit(main())
