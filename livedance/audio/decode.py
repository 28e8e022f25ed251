"""Audio decoding with PyAV and sample conversion shared by files and the microphone.

Every common format FFmpeg knows (MP3, WAV, FLAC, OGG, M4A...) decodes to float32 blocks of
shape (n, channels) at the file's own rate; ``livedance.features`` mixes down and resamples.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from livedance.errors import AudioError

log = logging.getLogger("livedance")


def check_audio_path(path: str | os.PathLike) -> Path:
    """Return ``path`` after checking it names a non-empty regular file."""
    p = Path(path)
    if not p.exists():
        raise AudioError(f"audio file {p} does not exist")
    if p.is_dir():
        raise AudioError(f"{p} is a directory, not an audio file")
    if p.stat().st_size == 0:
        raise AudioError(f"audio file {p} is empty")
    return p


def to_float32(block: np.ndarray) -> np.ndarray:
    """Convert int or float samples to float32 in [-1, 1]; NaN/inf become 0, overs are clipped.

    Args:
        block: samples (n,) or (n, channels) of any integer or float dtype.

    Returns:
        float32 array of the same shape.
    """
    a = np.asarray(block)
    if a.dtype.kind == "i":
        out = a.astype(np.float32) / float(2 ** (8 * a.dtype.itemsize - 1))
    elif a.dtype.kind == "u":
        half = float(2 ** (8 * a.dtype.itemsize - 1))
        out = (a.astype(np.float32) - half) / half
    elif a.dtype.kind == "f":
        out = a.astype(np.float32, copy=True)
    else:
        raise AudioError(f"audio samples of type {a.dtype} are not supported")
    if not np.isfinite(out).all():
        np.nan_to_num(out, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
    np.clip(out, -1.0, 1.0, out=out)
    return out


def mixdown(block: np.ndarray) -> np.ndarray:
    """(n,) or (n, channels) float32 -> (n,) float32 mono (mean of the channels)."""
    if block.ndim == 1:
        return block
    if block.ndim != 2:
        raise AudioError(f"audio block of shape {block.shape} is neither (n,) nor (n, channels)")
    if block.shape[1] == 1:
        return block[:, 0]
    if block.shape[1] == 2:  # the common case, without the reduction's set-up: same numbers
        return (block[:, 0] + block[:, 1]) * np.float32(0.5)
    return block.mean(axis=1, dtype=np.float32)


def _frame_to_array(frame) -> np.ndarray:
    """A PyAV AudioFrame -> (n, channels) array in its native dtype."""
    arr = frame.to_ndarray()
    channels = len(frame.layout.channels)
    if frame.format.is_planar:
        return arr.T  # (channels, n) -> (n, channels)
    return arr.reshape(-1, channels)


def _open(path: Path):
    import av

    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, UnicodeDecodeError, ValueError) as err:
        raise AudioError(
            f"cannot read audio file {path}: not a known audio format ({err})"
        ) from None
    streams = [s for s in container.streams if s.type == "audio"]
    if not streams:
        container.close()
        raise AudioError(f"{path} contains no audio stream")
    return container, streams[0]


def _iter_raw(
    path: str | os.PathLike, start: float, duration: float | None
) -> Iterator[tuple[np.ndarray, int]]:
    """The codec frames of ``path`` in the span, as (n, channels) arrays in their native dtype."""
    import av

    p = check_audio_path(path)
    if start < 0:
        raise AudioError(f"start {start} s is negative")
    if duration is not None and duration <= 0:
        raise AudioError(f"duration {duration} s must be positive")
    container, stream = _open(p)
    skip: int | None = None
    remaining: int | None = None
    produced = 0
    try:
        try:
            for frame in container.decode(stream):
                sr = int(frame.sample_rate)
                if skip is None:
                    skip = int(round(start * sr))
                    remaining = None if duration is None else int(round(duration * sr))
                block = _frame_to_array(frame)
                if skip:
                    drop = min(skip, len(block))
                    block = block[drop:]
                    skip -= drop
                if remaining is not None:
                    block = block[:remaining]
                    remaining -= len(block)
                if len(block):
                    produced += len(block)
                    yield block, sr
                if remaining == 0:
                    break
        except av.error.FFmpegError as err:
            if produced == 0:
                raise AudioError(f"cannot decode audio file {p}: {err}") from None
            # A truncated or damaged file: keep what decoded, as players do, and say so.
            log.warning(
                "%s is damaged or truncated after %.2f s (%s); using the audio before that",
                p,
                produced / max(sr, 1),
                err,
            )
    finally:
        container.close()
    if produced == 0:
        if skip:
            raise AudioError(f"start {start} s is beyond the end of {p}")
        raise AudioError(f"audio file {p} holds no decodable samples")


def iter_audio_blocks(
    path: str | os.PathLike, *, start: float = 0.0, duration: float | None = None
) -> Iterator[tuple[np.ndarray, int]]:
    """Decode ``path`` as a stream of float32 blocks (n, channels) at the file's rate.

    Args:
        path: the audio file.
        start: seconds to skip from the beginning (exact to the sample).
        duration: seconds to return after ``start``; None for the rest of the file.

    Yields:
        (block, samplerate) pairs, one per codec frame.

    Raises:
        AudioError: missing, empty, unreadable or corrupt file, or a span outside the audio.
    """
    for block, sr in _iter_raw(path, start, duration):
        yield to_float32(block), sr


def iter_large_blocks(
    path: str | os.PathLike,
    *,
    start: float = 0.0,
    duration: float | None = None,
    seconds: float = 0.2,
) -> Iterator[tuple[np.ndarray, int]]:
    """``iter_audio_blocks`` joined into blocks of at least ``seconds`` (the last may be shorter).

    A codec frame is about a thousand samples, and the feature extractor pays a fixed cost per
    block. Measured here (180 s of MP3, one core): blocks of 0.2 s cost the least; much larger
    ones (1 s) were up to 5x slower on some runs. Offline paths (``extract_file``, replay) read
    audio through this. The codec frames are joined before ``to_float32`` (an elementwise
    conversion, so the same samples), which then runs once per block instead of once per frame.
    """
    pending: list[np.ndarray] = []
    n = 0
    rate = 0
    for block, rate in _iter_raw(path, start, duration):
        if pending and block.dtype != pending[0].dtype:  # a format change inside the stream
            yield to_float32(np.concatenate(pending)), rate
            pending, n = [], 0
        pending.append(block)
        n += len(block)
        if n >= seconds * rate:
            yield to_float32(np.concatenate(pending) if len(pending) > 1 else pending[0]), rate
            pending, n = [], 0
    if pending:
        yield to_float32(np.concatenate(pending)), rate


def load_audio(
    path: str | os.PathLike, *, start: float = 0.0, duration: float | None = None
) -> tuple[np.ndarray, int]:
    """Decode ``path`` whole: float32 (n, channels) at the file's own rate, and that rate."""
    blocks: list[np.ndarray] = []
    sr = 0
    for block, sr in iter_audio_blocks(path, start=start, duration=duration):  # noqa: B007
        blocks.append(block)
    return np.concatenate(blocks, axis=0), sr


def probe_duration(path: str | os.PathLike) -> float:
    """Duration in seconds from the container header (decodes when the header has none)."""
    p = check_audio_path(path)
    container, stream = _open(p)
    try:
        if stream.duration is not None and stream.time_base is not None:
            return float(stream.duration * stream.time_base)
        if container.duration is not None:
            return container.duration / 1_000_000
    finally:
        container.close()
    n, sr = 0, 1
    for block, sr in iter_audio_blocks(p):  # noqa: B007
        n += len(block)
    return n / sr
