"""A feature cache keyed by audio file content and feature settings (no MP3 decode per epoch)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from livedance.atomic import atomic_path
from livedance.errors import OutputError
from livedance.features import FEATURE_VERSION, FeatureConfig, extract_file


def default_cache_dir() -> Path:
    """``$LIVEDANCE_CACHE`` or ``$XDG_CACHE_HOME/livedance/features`` (``~/.cache/...``)."""
    env = os.environ.get("LIVEDANCE_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "livedance" / "features"


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 of the file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def cache_key(path: str | os.PathLike, config: FeatureConfig, n_frames: int | None) -> str:
    settings = json.dumps(
        {"features": config.to_dict(), "n_frames": n_frames, "version": FEATURE_VERSION},
        sort_keys=True,
    )
    h = hashlib.sha256((file_digest(path) + settings).encode())
    return h.hexdigest()[:32]


def cached_arrays(
    path: str | os.PathLike,
    kind: str,
    compute,
    *,
    cache_dir: str | os.PathLike | None | bool = None,
) -> dict[str, np.ndarray]:
    """``compute()`` (a dict of arrays made from the file ``path``), read from / written to the
    cache, keyed by the file's content and ``kind`` (name and version of what is computed).

    Dance-with-Melody's skeletons.json files are 3 MB of JSON each: parsing the dataset's 41
    took 3-10 s per load; their arrays come back from the cache in a few milliseconds.
    """
    if cache_dir is False:
        return compute()
    root = Path(cache_dir) if cache_dir else default_cache_dir()
    h = hashlib.sha256((file_digest(path) + kind).encode()).hexdigest()[:32]
    entry = root / f"{kind}-{h}.npz"
    if entry.is_file():
        try:
            with np.load(entry, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, KeyError):
            pass  # a damaged entry is recomputed below
    arrays = compute()
    try:
        root.mkdir(parents=True, exist_ok=True)
        with atomic_path(entry) as tmp, open(tmp, "wb") as f:
            np.savez(f, **arrays)
    except (OSError, OutputError):
        pass  # a read-only cache only costs time
    return arrays


def _fill_one(args: tuple) -> None:
    path, config, cache_dir = args
    try:
        cached_features(path, config, cache_dir=cache_dir)
    except Exception:  # noqa: BLE001 - the caller's own load reports what is wrong with the file
        pass


def fill_cache(
    paths: list[Path],
    config: FeatureConfig,
    *,
    cache_dir: str | os.PathLike | None = None,
    jobs: int | None = None,
) -> int:
    """Extract the features of the ``paths`` not yet in the cache, ``jobs`` files at a time.

    A cold cache (a fresh machine, CI) costs a minute of extraction for the whole dataset on one
    core; this spreads it over the cores (``jobs``: default one process per core, at most 4).
    Files that fail are left for the caller's ``cached_features``, which names the error.
    Returns the number of files that were missing.
    """
    root = Path(cache_dir) if cache_dir else default_cache_dir()
    missing = []
    for p in paths:
        try:
            if not (root / f"{cache_key(p, config, None)}.npy").is_file():
                missing.append(p)
        except OSError:
            pass  # unreadable: reported by the caller
    jobs = min(jobs or os.cpu_count() or 1, 4, len(missing))
    if jobs >= 2:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn: the caller may run threads (torch, numba, a progress bar)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(jobs, mp_context=ctx) as pool:
            list(pool.map(_fill_one, [(p, config, cache_dir) for p in missing]))
    return len(missing)


def cached_features(
    path: str | os.PathLike,
    config: FeatureConfig,
    *,
    n_frames: int | None = None,
    cache_dir: str | os.PathLike | None | bool = None,
) -> np.ndarray:
    """``extract_file(path, config, n_frames=...)``, read from / written to the cache.

    Args:
        cache_dir: directory of the cache; None for the default, False to bypass it.
    """
    if cache_dir is False:
        return extract_file(path, config, n_frames=n_frames)
    root = Path(cache_dir) if cache_dir else default_cache_dir()
    entry = root / f"{cache_key(path, config, n_frames)}.npy"
    if entry.is_file():
        try:
            feats = np.load(entry, allow_pickle=False)
            if feats.ndim == 2 and feats.shape[1] == config.dim:
                return feats
        except (OSError, ValueError):
            pass  # a damaged entry is recomputed below
    feats = extract_file(path, config, n_frames=n_frames)
    try:
        root.mkdir(parents=True, exist_ok=True)
        with atomic_path(entry) as tmp, open(tmp, "wb") as f:
            np.save(f, feats)
    except (OSError, OutputError):
        pass  # a read-only cache only costs time
    return feats
