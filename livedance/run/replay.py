"""Replay songs offline into pose files and videos (``livedance replay`` and ``demo``).

The offline path, one for replay and eval: decode -> the same ``FeatureExtractor`` as the live
microphone, fed 0.2 s of audio at a time, both on the calling thread -> ``Dancer.run`` (the
compiled live step looping over every frame of the piece in one call, without the GIL) on a
second thread, in pieces of ``MODEL_PIECE`` frames, so the model steps one piece while the next
is decoded and analysed. Decoding on a third thread was slower with both cores free (92x
against 133x real time for 180 s, `benchmarks/README.md`): decoding and the extractor both need
the GIL for most of their time, and three threads handing it over cost more than they overlap.
Tests show it gives the poses ``Dancer.step`` gives frame by frame.
Every output is written atomically after the whole dance is computed: an interrupted run leaves
no half file. ``replay_many`` runs a set of songs, several processes at a time.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from livedance.audio.decode import iter_large_blocks, probe_duration
from livedance.errors import AudioError
from livedance.sinks.posefile import PoseFile, check_output_path, save_poses

MODEL_PIECE = 50  # frames handed to the model thread at a time (2 s): fewer, larger calls
# keep its Python work (decoding channels, the rig, grounding) off the feature thread's GIL


class _ModelThread:
    """``Dancer.run`` on a second thread over the feature pieces the decoding thread hands it.

    The compiled step releases the GIL, so the model steps one piece of music while the next is
    decoded and analysed: the two halves of replay use both cores. A bounded queue keeps memory
    flat; an error in the model is raised in the caller by ``put`` or ``finish``.
    """

    def __init__(self, dancer) -> None:
        from livedance.model.ground import Grounder

        self.dancer = dancer
        # feet on the floor, as live and play have them (model.ground): the root's height is
        # its height above the floor, in pose files and videos alike
        self.grounder = Grounder(dancer.skeleton, dancer.fps)
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=8)
        self._joints: list[np.ndarray] = []
        self._roots: list[np.ndarray] = []
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="livedance-replay", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while (feats := self._queue.get()) is not None:
            if self._error is not None or not len(feats):
                continue
            try:
                joints, root = self.dancer.run(feats)
                joints, root = self.grounder.run(joints, root)
            except BaseException as err:  # raised again in the decoding thread
                self._error = err
                continue
            self._joints.append(joints)
            if root is not None:
                self._roots.append(root)

    def put(self, feats: np.ndarray) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(feats)

    def finish(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Wait for the last piece; joints (T, J, D) and root (T, 3) | None of the whole span."""
        self.close()
        if self._error is not None:
            raise self._error
        J, D = self.dancer.skeleton.n_joints, self.dancer.skeleton.dim
        joints = np.concatenate(self._joints) if self._joints else np.zeros((0, J, D), np.float32)
        roots = np.concatenate(self._roots) if self._roots else None
        return joints, roots

    def close(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()


@dataclass
class Replay:
    """A replayed dance and how long it took."""

    poses: PoseFile
    audio_seconds: float
    compute_seconds: float


def replay_song(
    song: str | Path,
    dancer,
    *,
    start: float = 0.0,
    duration: float | None = None,
    seed: int = 0,
    progress: bool = True,
) -> Replay:
    """Dance to ``song`` (or its span from ``start`` for ``duration`` seconds).

    Raises:
        AudioError: unreadable song, a span outside it, or fewer frames than the lookback.
    """
    from livedance.features import FeatureExtractor

    song = Path(song)
    if start < 0:
        raise AudioError(f"--start {start:g} s is negative")
    if duration is not None and duration <= 0:
        raise AudioError(f"--duration {duration:g} s must be positive")
    length = probe_duration(song)
    if start >= length:
        raise AudioError(f"--start {start:g} s is beyond the end of {song} ({length:.2f} s long)")
    if duration is not None and start + duration > length + 0.05:
        raise AudioError(
            f"--start {start:g} s + --duration {duration:g} s goes past the end of {song} "
            f"({length:.2f} s long)"
        )
    span = (length - start) if duration is None else duration
    cfg = dancer.feature_config
    dancer.reset(seed)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=round(span, 1),
            unit="s",
            desc=f"replay {song.name}",
            file=sys.stderr,
            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]",
        )
    t0 = time.perf_counter()
    decoder = iter_large_blocks(song, start=start, duration=duration)
    model = _ModelThread(dancer)
    extractor = None
    samples = 0
    rate = 0
    piece: list[np.ndarray] = []  # feature frames not yet handed to the model
    waiting = 0
    try:
        for block, rate in decoder:
            if extractor is None:
                extractor = FeatureExtractor(cfg, input_rate=rate)
            samples += len(block)
            feats = extractor.push(block)
            piece.append(feats)
            waiting += len(feats)
            if waiting >= MODEL_PIECE:
                model.put(np.concatenate(piece))
                piece, waiting = [], 0
            if bar is not None:
                bar.update(min(len(block) / rate, bar.total - bar.n))
        if extractor is None:
            raise AudioError(f"{song} holds no audio in the span asked for")
        piece.append(extractor.flush())
        model.put(np.concatenate(piece))
        joints, roots = model.finish()
    finally:
        decoder.close()
        model.close()
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0
    audio_s = samples / rate
    lookback = int(getattr(getattr(dancer, "config", None), "lookback", 1))
    if audio_s * cfg.fps < lookback:
        raise AudioError(
            f"{song}: {audio_s:.2f} s of audio gives {len(joints)} frames, fewer than the "
            f"model's lookback of {lookback} frames ({lookback / cfg.fps:.2f} s)"
        )
    n = int(round(audio_s * cfg.fps))  # frames of the span; flush pads only a partial frame
    poses = PoseFile(
        poses=joints[:n].astype(np.float32),
        root=roots[:n].astype(np.float32) if roots is not None else None,
        fps=float(cfg.fps),
        skeleton=dancer.skeleton.name,
        joint_names=list(dancer.skeleton.joint_names),
        audio_start=float(start),
        audio=str(song),
    )
    return Replay(poses, audio_s, elapsed)


def write_outputs(
    rep: Replay,
    dancer,
    out: Path | None,
    video: Path | None,
    size: tuple[int, int] = (640, 360),
    progress: bool = True,
    view: dict | None = None,
) -> list[Path]:
    """Write the pose file and/or the video (atomically); return the paths written.

    ``view``: what the picture shows (``render_video``'s camera, trail, floor, background).
    """
    written = []
    if out is not None:
        written.append(save_poses(out, rep.poses))
    if video is not None:
        from livedance.render import render_video

        pf = rep.poses
        written.append(
            render_video(
                pf.poses,
                pf.root,
                None,
                dancer.skeleton,
                pf.fps,
                video,
                audio_path=pf.audio,
                audio_start=pf.audio_start,
                size=size,
                progress=progress,
                **(view or {}),
            )  # fmt: skip
        )
    return written


# -- many songs at once -----------------------------------------------------------------------

AUDIO_SUFFIXES = (".mp3", ".wav", ".flac", ".ogg", ".m4a", ".aac", ".opus", ".aiff", ".aif")


def find_songs(paths: list[str | Path]) -> list[Path]:
    """Files as given, folders expanded to the audio files inside them (sorted, not recursive).

    Raises:
        AudioError: a path that does not exist, or a folder holding no audio file.
    """
    songs: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.suffix.lower() in AUDIO_SUFFIXES)
            if not found:
                raise AudioError(f"folder {p} holds no audio file ({', '.join(AUDIO_SUFFIXES)})")
            songs += found
        elif p.exists():
            songs.append(p)
        else:
            raise AudioError(f"audio file {p} does not exist")
    return songs


@dataclass
class BatchItem:
    """One song of a batch: what was written, or the error that stopped it."""

    song: Path
    written: list[Path]
    audio_seconds: float = 0.0
    compute_seconds: float = 0.0
    error: str | None = None


def batch_outputs(song: Path, out_dir: Path, fmt: str, videos: bool) -> tuple[Path, Path | None]:
    """The pose file and video paths of ``song`` in a batch: ``out_dir/<stem>.<fmt>`` (.mp4)."""
    return out_dir / f"{song.stem}.{fmt}", (out_dir / f"{song.stem}.mp4") if videos else None


_worker_dancer = None


def _batch_init(
    model: str,
    temperature: float = 1.0,
    tempo_follow: bool = True,
    tempo_rate: float | None = None,
    genre: str | None = None,
) -> None:
    global _worker_dancer
    from livedance.model.dancer import load_dancer
    from livedance.run.hooks import set_genre

    _worker_dancer = load_dancer(model)
    _worker_dancer.temperature = temperature
    _worker_dancer.tempo_follow = tempo_follow
    _worker_dancer.fixed_tempo = tempo_rate
    set_genre(_worker_dancer, genre, model)


def _batch_one(args: tuple) -> BatchItem:
    song, out_dir, fmt, videos, size, seed, start, duration = args
    from livedance.errors import LivedanceError

    out, video = batch_outputs(song, out_dir, fmt, videos)
    try:
        rep = replay_song(song, _worker_dancer, start=start, duration=duration, seed=seed,
                          progress=False)  # fmt: skip
        written = write_outputs(rep, _worker_dancer, out, video, size, progress=False)
    except LivedanceError as err:
        return BatchItem(song, [], error=str(err))
    return BatchItem(song, written, rep.audio_seconds, rep.compute_seconds)


def replay_many(
    songs: list[Path],
    model: str | Path,
    out_dir: Path,
    *,
    fmt: str = "npz",
    videos: bool = False,
    size: tuple[int, int] = (640, 360),
    seed: int = 0,
    temperature: float = 1.0,
    tempo_follow: bool = True,
    tempo_rate: float | None = None,
    genre: str | None = None,
    start: float = 0.0,
    duration: float | None = None,
    jobs: int = 1,
    progress: bool = True,
) -> list[BatchItem]:
    """Replay every song into ``out_dir``, ``jobs`` songs at a time (one process each).

    A song that fails (unreadable, too short ...) is reported in its ``BatchItem`` and the
    others go on. One progress bar counts the seconds of music of the whole set.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    check_output_path(out_dir / f"x.{fmt}")  # the folder and the format, before any work
    lengths = {}
    for s in songs:
        try:
            lengths[s] = probe_duration(s) - start if duration is None else duration
        except AudioError:
            lengths[s] = 0.0  # its replay reports the error
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(sum(lengths.values()), 1), unit="s", file=sys.stderr,
                   desc=f"replay {len(songs)} songs",
                   bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s [{elapsed}<{remaining}]")  # fmt: skip
    tasks = [(s, out_dir, fmt, videos, size, seed, start, duration) for s in songs]
    items: list[BatchItem] = []
    try:
        if jobs <= 1:
            _batch_init(str(model), temperature, tempo_follow, tempo_rate, genre)
            results = map(_batch_one, tasks)
            pool = None
        else:
            # spawn, not fork: the parent already runs threads (numba, torch, tqdm)
            ctx = multiprocessing.get_context("spawn")
            pool = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_batch_init,
                                       initargs=(str(model), temperature, tempo_follow,
                                                 tempo_rate, genre))  # fmt: skip
            results = pool.map(_batch_one, tasks)
        for item in results:
            items.append(item)
            if bar is not None:
                bar.update(min(max(lengths[item.song], 0.0), bar.total - bar.n))
                if item.error:
                    bar.write(f"livedance: warning: {item.song}: {item.error}")
        if pool is not None:
            pool.shutdown()
    finally:
        if bar is not None:
            bar.close()
    return items


def make_demo(
    outdir: Path,
    dancer,
    *,
    seconds: float = 24.0,
    bpm: float = 120.0,
    seed: int = 0,
    size: tuple[int, int] = (640, 360),
    progress: bool = True,
) -> tuple[Path, Path, Path, Replay]:
    """Synthesise music, dance to it, write ``demo.wav``, ``demo.npz`` and ``demo.mp4``.

    The three files change together: all are written as temporaries and renamed into place
    only once the video is done, so a failed or interrupted demo leaves the old ones as they
    were.
    """
    from livedance.atomic import atomic_path
    from livedance.audio.synth import synth_song, write_wav

    wav, npz, mp4 = outdir / "demo.wav", outdir / "demo.npz", outdir / "demo.mp4"
    rate = 44100
    with atomic_path(wav) as tmp_wav, atomic_path(npz) as tmp_npz, atomic_path(mp4) as tmp_mp4:
        write_wav(tmp_wav, synth_song(seconds, bpm=bpm, rate=rate, seed=seed), rate)
        rep = replay_song(tmp_wav, dancer, seed=seed, progress=progress)
        write_outputs(rep, dancer, None, tmp_mp4, size, progress=progress)  # the song's audio
        rep.poses.audio = str(wav)  # the pose file names the song as it will be called
        save_poses(tmp_npz, rep.poses)
    return wav, npz, mp4, rep
