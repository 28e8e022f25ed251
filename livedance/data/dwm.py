"""Dance-with-Melody loader: DANCE_<G>_<N>/{audio.mp3, config.json, skeletons.json}, 25 fps, 3D.

Skeleton frame ``i`` belongs to audio frame ``start_position + i`` (audio time
``(start_position + i) / 25`` s); the first ``min(length, end - start)`` frames are used.
Joints are converted from centimetres to metres; ``center`` (the root trajectory) is kept next
to the root-relative joints.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from livedance.data import Sequence, load_each
from livedance.data.cache import cached_arrays, cached_features, fill_cache
from livedance.errors import DataError
from livedance.features import FeatureConfig
from livedance.skeleton import DWM23

DWM_FPS = 25.0
GENRE_NAMES = {"C": "cha-cha", "R": "rumba", "T": "tango", "W": "waltz"}  # DANCE_<G>_<N>'s G
AUTO_GENRE = "auto"  # --genre's default: the music genre estimator's reading


def genre_code(text: str) -> str | None:
    """A genre a performer names (``--genre``, ``/livedance/control/genre``): a name of
    ``GENRE_NAMES`` or its code, any case, -> the code; ``auto`` -> None (the estimator's
    reading). ValueError naming the choices for anything else."""
    t = str(text).strip().lower()
    if t == AUTO_GENRE:
        return None
    for code, name in GENRE_NAMES.items():
        if t in (name, code.lower()):
            return code
    raise ValueError(f"{text!r} is not a genre ({', '.join([AUTO_GENRE, *GENRE_NAMES.values()])})")


AUDIO_NAMES = ("audio.mp3", "audio.wav", "audio.flac", "audio.ogg", "audio.m4a")


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise DataError(f"{path} is missing")
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DataError(f"{path} is not readable JSON ({err})") from None
    if not isinstance(data, dict):
        raise DataError(f"{path} does not hold a JSON object")
    return data


def _read_skeletons(folder: Path, cache_dir) -> dict[str, np.ndarray] | DataError:
    """skeletons.json's ``skeletons`` and ``center`` as float32 arrays (cached by content).

    Unreadable JSON raises; a missing or malformed field comes back as the DataError to raise
    after the audio check (the order of the messages as before the cache).
    """
    path = folder / "skeletons.json"
    if not path.is_file():
        _read_json(path)  # the "is missing" error

    def parse() -> dict[str, np.ndarray]:
        skel = _read_json(path)
        return {"joints": np.asarray(skel["skeletons"], dtype=np.float32),
                "center": np.asarray(skel["center"], dtype=np.float32)}  # fmt: skip

    try:
        return cached_arrays(path, "dwm-skeletons-1", parse, cache_dir=cache_dir)
    except (KeyError, TypeError, ValueError) as err:
        return DataError(f"{folder}: config.json or skeletons.json lacks a field ({err})")
    except OSError:
        return _read_json(path)  # unreadable: the JSON reader's error


def load_dwm_sequence(
    folder: str | os.PathLike,
    config: FeatureConfig,
    *,
    cache_dir: str | os.PathLike | None | bool = None,
) -> Sequence:
    """Load one DANCE_* folder; DataError/AudioError naming the file when it is unusable."""
    folder = Path(folder)
    if config.fps != DWM_FPS:
        raise DataError(f"Dance-with-Melody motion is {DWM_FPS:g} fps; features are {config.fps:g}")
    cfg = _read_json(folder / "config.json")
    skel = _read_skeletons(folder, cache_dir)
    audio = next((folder / n for n in AUDIO_NAMES if (folder / n).is_file()), None)
    if audio is None:
        raise DataError(f"{folder} has no audio file ({', '.join(AUDIO_NAMES)})")
    try:
        start = int(cfg["start_position"])
        end = int(cfg["end_position"])
        if isinstance(skel, DataError):
            raise skel
        joints, center = skel["joints"], skel["center"]
    except (KeyError, TypeError, ValueError) as err:
        raise DataError(f"{folder}: config.json or skeletons.json lacks a field ({err})") from None
    if joints.ndim != 3 or joints.shape[1:] != (DWM23.n_joints, 3):
        raise DataError(
            f"{folder / 'skeletons.json'}: skeletons of shape {joints.shape}, "
            f"expected (T, {DWM23.n_joints}, 3)"
        )
    if center.shape != (len(joints), 3):
        raise DataError(
            f"{folder / 'skeletons.json'}: center of shape {center.shape} does not "
            f"match {len(joints)} frames"
        )
    n = min(len(joints), end - start)
    feats = cached_features(audio, config, cache_dir=cache_dir)
    n = min(n, len(feats) - start)
    if n <= 0 or start < 0:
        raise DataError(f"{folder}: no frame lies inside the audio (start {start}, {n} frames)")
    if not (np.isfinite(joints[:n]).all() and np.isfinite(center[:n]).all()):
        raise DataError(f"{folder / 'skeletons.json'} holds NaN or infinite positions")
    genre = folder.name.split("_")[1] if folder.name.count("_") >= 2 else "?"
    return Sequence(
        name=folder.name,
        genre=genre,
        features=np.ascontiguousarray(feats[start : start + n], dtype=np.float32),
        poses=joints[:n] * DWM23.raw_scale,
        mask=np.ones((n, DWM23.n_joints), dtype=bool),
        root=center[:n] * DWM23.raw_scale,
        fps=DWM_FPS,
        skeleton=DWM23,
        audio_path=audio,
        audio_start=start / DWM_FPS,
    )


def load_dwm(
    root: Path,
    config: FeatureConfig,
    *,
    cache_dir: str | os.PathLike | None | bool = None,
    progress: bool = False,
) -> list[Sequence]:
    """Every usable DANCE_* folder under ``root`` (or ``root`` itself if it is one)."""
    folders = sorted(p for p in root.glob("DANCE_*") if p.is_dir())
    if not folders and (root / "skeletons.json").is_file():
        folders = [root]
    if cache_dir is not False and len(folders) > 1:  # a cold cache: extract on every core first
        audio = [next((f / n for n in AUDIO_NAMES if (f / n).is_file()), None) for f in folders]
        fill_cache([a for a in audio if a is not None], config, cache_dir=cache_dir or None)
    return load_each(
        folders,
        lambda folder: load_dwm_sequence(folder, config, cache_dir=cache_dir),
        progress=progress,
    )
