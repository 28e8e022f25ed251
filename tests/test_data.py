"""Dataset loaders (Dance-with-Melody, OpenPose JSON), splits, windows and the feature cache."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import music, write_wav

from livedance.data import Sequence, load_dataset, make_windows, split_sequences, window_starts
from livedance.data.cache import cache_key, cached_features
from livedance.data.dwm import load_dwm_sequence
from livedance.data.openpose import track_main_person
from livedance.errors import DataError
from livedance.features import FeatureConfig, extract_file
from livedance.skeleton import BODY25_TO_COCO18, COCO18, DWM23

CFG = FeatureConfig()


# --- Dance-with-Melody --------------------------------------------------------------------------
def test_dwm_sequence_aligns_frames_with_audio_time(dwm_dir):
    seq = load_dwm_sequence(dwm_dir / "DANCE_C_2", CFG)
    raw = json.loads((dwm_dir / "DANCE_C_2" / "skeletons.json").read_text())
    cfg = json.loads((dwm_dir / "DANCE_C_2" / "config.json").read_text())
    n = min(raw["length"], cfg["end_position"] - cfg["start_position"])
    assert len(seq) == n and seq.features.shape == (n, CFG.dim)
    assert seq.poses.shape == (n, 23, 3) and seq.root.shape == (n, 3)
    assert seq.audio_start == cfg["start_position"] / 25
    # centimetres -> metres, root kept apart
    np.testing.assert_allclose(seq.poses[7], np.asarray(raw["skeletons"][7]) / 100, rtol=1e-6)
    np.testing.assert_allclose(seq.root[7], np.asarray(raw["center"][7]) / 100, rtol=1e-6)
    assert 1.0 < np.ptp(seq.root[:, [0, 2]], axis=0).max() < 20  # the dancer travels metres
    # feature frame i is the song's frame start_position + i
    song = extract_file(dwm_dir / "DANCE_C_2" / "audio.mp3")
    s = cfg["start_position"]
    np.testing.assert_allclose(seq.features[:50], song[s : s + 50], atol=1e-6)
    assert seq.mask.all() and seq.skeleton is DWM23 and seq.genre == "C"


def test_dwm_short_sequences_use_the_shorter_length(dwm_dir):
    seq = load_dwm_sequence(dwm_dir / "DANCE_R_6", CFG)
    raw = json.loads((dwm_dir / "DANCE_R_6" / "skeletons.json").read_text())
    assert len(seq) == min(raw["length"], len(raw["skeletons"]))


def copy_seq(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for name in ("audio.mp3", "config.json", "skeletons.json"):
        shutil.copy(src / name, dst / name)
    return dst


def test_dwm_skips_broken_folders_with_a_warning(dwm_dir, tmp_path, caplog):
    copy_seq(dwm_dir / "DANCE_C_2", tmp_path / "DANCE_C_2")
    bad = copy_seq(dwm_dir / "DANCE_C_4", tmp_path / "DANCE_C_4")
    (bad / "audio.mp3").unlink()
    bad2 = copy_seq(dwm_dir / "DANCE_R_2", tmp_path / "DANCE_R_2")
    (bad2 / "skeletons.json").write_text("{not json")
    with caplog.at_level(logging.WARNING, logger="livedance"):
        seqs = load_dataset(tmp_path)
    assert [s.name for s in seqs] == ["DANCE_C_2"]
    text = caplog.text
    assert "DANCE_C_4" in text and "no audio file" in text
    assert "DANCE_R_2" in text and "skeletons.json" in text


def test_dataset_with_nothing_usable(dwm_dir, tmp_path):
    bad = copy_seq(dwm_dir / "DANCE_C_4", tmp_path / "DANCE_C_4")
    (bad / "config.json").unlink()
    with pytest.raises(DataError, match="no usable sequence"):
        load_dataset(tmp_path)


def test_empty_and_missing_dataset_dirs(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        load_dataset(tmp_path / "nope")
    with pytest.raises(DataError, match="neither Dance-with-Melody"):
        load_dataset(tmp_path)


# --- OpenPose JSON --------------------------------------------------------------------------------
def person(center, scale, conf=0.9, body25=True, missing=()):
    """A standing figure in COCO-18 layout around ``center`` (pixels), as OpenPose writes it."""
    offsets = np.array(
        [
            [0, -80],
            [0, -60],
            [-20, -60],
            [-30, -30],
            [-35, 0],
            [20, -60],
            [30, -30],
            [35, 0],
            [-12, 0],
            [-14, 40],
            [-15, 80],
            [12, 0],
            [14, 40],
            [15, 80],
            [-5, -85],
            [5, -85],
            [-10, -82],
            [10, -82],
        ],
        dtype=float,
    )
    pts = np.asarray(center) + offsets * scale
    kp = np.concatenate([pts, np.full((18, 1), conf)], axis=1)
    kp[list(missing)] = 0.0
    if body25:
        full = np.zeros((25, 3))
        full[list(BODY25_TO_COCO18)] = kp
        full[8] = [*(pts[8] + pts[11]) / 2, conf]
        kp = full
    return {"person_id": [-1], "pose_keypoints_2d": kp.ravel().round(3).tolist()}


def write_openpose(
    folder: Path, n_frames: int, fps: float = 25.0, seed: int = 0, body25: bool = True
) -> Path:
    """A real-format OpenPose sequence: a dancer moving right, a viewer, gaps and empty frames."""
    folder.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    for t in range(n_frames):
        people = []
        if t % 17 != 5:  # some frames have nobody
            x = 400 + 4 * t + 10 * np.sin(t / 3)
            missing = (4, 7) if t % 5 == 0 else ()  # wrists sometimes undetected
            people.append(person((x, 300 + rng.normal(0, 1)), 1.5, body25=body25, missing=missing))
            people.append(person((1500, 320), 0.6, conf=0.6, body25=body25))  # a viewer
        doc = {"version": 1.3, "people": people}
        (folder / f"clip_{t:012d}_keypoints.json").write_text(json.dumps(doc))
    write_wav(folder / "audio.wav", music(n_frames / fps + 0.1, 22050, 2, seed), 22050)
    return folder


def test_openpose_tracks_the_dancer_and_marks_gaps(tmp_path):
    write_openpose(tmp_path / "seq_a", 60)
    seqs = load_dataset(tmp_path, cache_dir=tmp_path / "cache")
    assert len(seqs) == 1
    seq = seqs[0]
    assert seq.skeleton is COCO18 and seq.poses.shape == (60, 18, 2) and seq.root is None
    assert seq.features.shape == (60, CFG.dim)
    # empty frames: everything undetected and zero
    assert not seq.mask[5].any() and not seq.mask[22].any()
    assert (seq.poses[5] == 0).all()
    # wrists missing every 5th frame
    assert not seq.mask[10, 4] and not seq.mask[10, 7] and seq.mask[10, 3]
    assert seq.mask[11].all()
    # the dancer (not the viewer at x=1500) is kept: it moves right steadily
    neck_x = seq.poses[seq.mask[:, 1], 1, 0]
    assert (np.diff(neck_x) > -0.05).all() and neck_x[-1] - neck_x[0] > 0.3
    assert 0 <= seq.poses[seq.mask].min() and seq.poses[seq.mask].max() <= 1.0 + 1e-6


def test_openpose_coco18_files_and_image_size(tmp_path):
    folder = write_openpose(tmp_path / "s", 30, body25=False)
    (folder / "meta.json").write_text(json.dumps({"fps": 30, "width": 1920, "height": 1080}))
    seq = load_dataset(tmp_path, cache_dir=False)[0]
    assert seq.fps == 30
    assert seq.poses[0, 1, 0] == pytest.approx((400 + 0) / 1920, abs=1e-3)


def test_tracker_ignores_a_viewer_that_comes_closer():
    a = np.zeros((18, 3))
    a[:, :2] = np.arange(36).reshape(18, 2)
    a[:, 2] = 1
    viewer = a.copy()
    viewer[:, 0] += 500
    frames = [[a, viewer], [viewer, a + 1], [viewer]]
    tracked = track_main_person(frames)
    assert tracked[1, 0, 0] == 1 and (tracked[2] == 0).all()


def test_openpose_bad_json_is_skipped_by_name(tmp_path, caplog):
    write_openpose(tmp_path / "good", 20)
    bad = write_openpose(tmp_path / "bad", 20, seed=1)
    (bad / "clip_000000000003_keypoints.json").write_text("{")
    with caplog.at_level(logging.WARNING, logger="livedance"):
        seqs = load_dataset(tmp_path, cache_dir=False)
    assert [s.name for s in seqs] == ["good"]
    assert "clip_000000000003_keypoints.json" in caplog.text


# --- splits, windows, cache ---------------------------------------------------------------------
def named_seqs(tmp_path):
    """Sequences with the dataset's genre counts (C 4, R 8, T 1, W 28), one short frame each."""
    seqs = []
    feats = np.zeros((1, CFG.dim), np.float32)
    for g, n in (("C", 4), ("R", 8), ("T", 1), ("W", 28)):
        for i in range(n):
            seqs.append(
                Sequence(
                    f"DANCE_{g}_{i}",
                    g,
                    feats,
                    np.zeros((1, 23, 3), np.float32),
                    np.ones((1, 23), bool),
                    None,
                    25.0,
                    DWM23,
                    tmp_path,
                    0.0,
                )
            )
    return seqs


def test_split_by_sequence_deterministic_and_stratified(tmp_path):
    seqs = named_seqs(tmp_path)
    a, b = split_sequences(seqs, seed=3), split_sequences(list(reversed(seqs)), seed=3)
    assert a.names() == b.names()
    names = a.names()
    assert sorted(sum(names.values(), [])) == sorted(s.name for s in seqs)
    assert not set(names["train"]) & set(names["test"])
    assert len(names["test"]) == len(names["val"]) == 6
    for part in ("val", "test"):
        assert {n.split("_")[1] for n in names[part]} >= {"C", "R", "W"}
    assert split_sequences(seqs, seed=4).names() != names


def test_windows_shape_and_masks(tmp_path):
    write_openpose(tmp_path / "w", 40)
    seq = load_dataset(tmp_path, cache_dir=False)[0]
    music_w, past, target, mask = make_windows(seq, lookback=15)
    n = 40 - 15
    assert music_w.shape == (n, 16, CFG.dim) and past.shape == (n, 15, 36)
    assert target.shape == (n, 36) and mask.shape == (n, 36)
    np.testing.assert_array_equal(target[3], seq.poses[18].ravel())
    np.testing.assert_array_equal(past[3, -1], seq.poses[17].ravel())
    np.testing.assert_array_equal(mask[0], np.repeat(seq.mask[15], 2))
    assert len(window_starts(10, 15)) == 0


def test_feature_cache_hits_and_keys(tmp_path):
    wav = write_wav(tmp_path / "a.wav", music(2.0, 22050), 22050)
    cache = tmp_path / "cache"
    first = cached_features(wav, CFG, cache_dir=cache)
    entries = list(cache.glob("*.npy"))
    assert len(entries) == 1
    np.save(entries[0], first * 0 + 7)  # prove the second call reads the cache
    assert (cached_features(wav, CFG, cache_dir=cache) == 7).all()
    assert cache_key(wav, CFG, None) != cache_key(wav, CFG, 40)
    assert cache_key(wav, CFG, None) != cache_key(wav, FeatureConfig(n_mfcc=13), None)
    write_wav(wav, music(2.0, 22050, seed=5), 22050)  # new content, new key
    assert not (cached_features(wav, CFG, cache_dir=cache) == 7).all()


def test_fill_cache_extracts_the_missing_files_on_several_cores(tmp_path):
    from livedance.data.cache import fill_cache

    wavs = [write_wav(tmp_path / f"{i}.wav", music(1.5, 22050, seed=i), 22050) for i in range(3)]
    cache = tmp_path / "cache"
    cached_features(wavs[0], CFG, cache_dir=cache)  # one is there already
    assert fill_cache([*wavs, tmp_path / "missing.wav"], CFG, cache_dir=cache, jobs=2) == 2
    assert len(list(cache.glob("*.npy"))) == 3
    for w in wavs:  # what the processes wrote is what extraction gives
        entry = cache / f"{cache_key(w, CFG, None)}.npy"
        np.testing.assert_array_equal(np.load(entry), extract_file(w, CFG))
    assert fill_cache(wavs, CFG, cache_dir=cache) == 0


def test_dwm_skeletons_come_back_from_the_cache_as_parsed(tmp_path):
    rng = np.random.default_rng(0)
    folder = tmp_path / "DANCE_W_1"
    folder.mkdir()
    write_wav(folder / "audio.wav", music(2.5, 22050), 22050)
    (folder / "config.json").write_text(json.dumps({"start_position": 2, "end_position": 50}))
    raw = {
        "skeletons": rng.normal(0, 30, (50, 23, 3)).tolist(),
        "center": rng.normal(0, 50, (50, 3)).tolist(),
    }  # fmt: skip  (centimetres)
    (folder / "skeletons.json").write_text(json.dumps(raw))
    cache = tmp_path / "cache"
    first = load_dwm_sequence(folder, CFG, cache_dir=cache)
    assert len(list(cache.glob("dwm-skeletons-1-*.npz"))) == 1
    again = load_dwm_sequence(folder, CFG, cache_dir=cache)
    uncached = load_dwm_sequence(folder, CFG, cache_dir=False)
    for seq in (again, uncached):
        np.testing.assert_array_equal(seq.poses, first.poses)
        np.testing.assert_array_equal(seq.root, first.root)
    np.testing.assert_allclose(first.root, np.array(raw["center"][:48]) / 100, rtol=1e-6)
    # a changed file is parsed anew (the key is the file's content)
    raw["center"][0][0] += 100.0
    (folder / "skeletons.json").write_text(json.dumps(raw))
    moved = load_dwm_sequence(folder, CFG, cache_dir=cache)
    assert moved.root[0, 0] == pytest.approx(first.root[0, 0] + 1.0, abs=1e-4)
    assert len(list(cache.glob("dwm-skeletons-1-*.npz"))) == 2
