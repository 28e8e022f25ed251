"""Metrics on hand-made motion whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from livedance.eval import metrics
from livedance.skeleton import COCO18, DWM23

FPS = 25.0


def still(t: int = 50, j: int = 23, d: int = 3, seed: int = 0) -> np.ndarray:
    pose = np.random.default_rng(seed).normal(size=(j, d))
    return np.repeat(pose[None], t, axis=0)


def travel(speed_profile: np.ndarray, j: int = 23) -> np.ndarray:
    """All joints move along x with the given per-frame step: joint speed is the profile."""
    x = np.concatenate([[0.0], np.cumsum(speed_profile[1:])])
    poses = np.zeros((len(x), j, 3))
    poses[:, :, 0] = x[:, None]
    poses[:, :, 1] = np.arange(j)[None, :] * 0.1
    return poses


def stop_on_beats(period: int, n: int) -> np.ndarray:
    """Motion whose speed falls to zero on every multiple of ``period`` frames."""
    t = np.arange(n)
    return travel(1.0 - np.cos(2 * np.pi * t / period))


def test_m1_is_mean_distance_to_centroid() -> None:
    pose = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 3.0, 0], [0, -3.0, 0]])
    poses = np.stack([pose, 2 * pose, pose + 5.0])
    np.testing.assert_allclose(metrics.m1(poses), [2.0, 4.0, 2.0])


def test_m2_is_per_joint_displacement() -> None:
    poses = np.zeros((3, 2, 3))
    poses[1, 0] = [3.0, 4.0, 0.0]
    poses[2, 0] = [3.0, 4.0, 1.0]
    np.testing.assert_allclose(metrics.m2(poses), [[5.0, 0.0], [1.0, 0.0]])


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 1.0),
        ([1.0, 2.0, 3.0], [2.0, 4.0, 6.0], 1.0),
        ([1.0, 0.0], [0.0, 1.0], 0.0),
        ([1.0, 0.0], [-1.0, 0.0], -1.0),
        ([0.0, 0.0], [0.0, 0.0], 1.0),
        ([0.0, 0.0], [1.0, 0.0], 0.0),
        ([1.0, 1.0, 7.0], [1.0, 1.0], 1.0),  # cut to the shorter
    ],
)
def test_cosine(a: list[float], b: list[float], expected: float) -> None:
    assert metrics.cosine(np.array(a), np.array(b)) == pytest.approx(expected)


def test_identical_dances_have_similarity_one() -> None:
    poses = stop_on_beats(10, 60) + np.random.default_rng(1).normal(size=(60, 23, 3)) * 0.01
    sim = metrics.similarity(poses, poses)
    assert list(sim) == ["M2", "M1", "a=0.5", "a=0.7", "a=0.9"]
    for value in sim.values():
        assert value == pytest.approx(1.0)


def test_mix_weights_m1_and_m2() -> None:
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(40, 23, 3)), rng.normal(size=(40, 23, 3))
    sim = metrics.similarity(a, b)
    c1 = metrics.cosine(metrics.m1(a), metrics.m1(b))
    c2 = metrics.cosine(metrics.m2(a), metrics.m2(b))
    assert sim["M1"] == pytest.approx(c1)
    assert sim["a=0.7"] == pytest.approx(0.7 * c1 + 0.3 * c2)


def test_score_table_own_song_beats_other_songs() -> None:
    rng = np.random.default_rng(3)
    truths = [rng.normal(size=(60, 23, 3)) * s for s in (0.2, 1.0, 3.0)]
    truths = [np.cumsum(t, axis=0) * 0.05 for t in truths]
    table = metrics.score_table(truths, truths)  # a "model" that reproduces the truth
    for row in table.values():
        assert row.cos_a == pytest.approx(1.0)
        assert row.cos_b < 1.0
        assert row.ratio > 1.0


def test_score_table_needs_pairs() -> None:
    with pytest.raises(ValueError, match="one real dance per generated"):
        metrics.score_table([still()], [])


def test_still_pose_has_no_motion() -> None:
    poses = still()
    assert np.all(metrics.m2(poses) == 0.0)
    assert np.all(metrics.joint_speed(poses, FPS) == 0.0)
    assert metrics.motion_beats(poses, FPS).size == 0
    assert (
        metrics.beat_alignment(np.array([10, 20, 30]), metrics.motion_beats(poses, FPS), FPS) == 0.0
    )
    assert metrics.jitter(poses, FPS) == 0.0
    assert metrics.freeze_fraction(poses, FPS) == 1.0


@pytest.mark.parametrize(
    ("signal", "expected"),
    [
        ([3, 1, 3], [1]),
        ([3, 1, 1, 3], [1]),  # a flat valley counts once, at its start
        ([1, 2, 3], []),  # ends never count
        ([3, 2, 1], []),
        ([2, 2, 2, 2], []),
        ([3, 1, 1], []),  # a valley that never rises again
        ([5, 1, 4, 0, 4], [1, 3]),
    ],
)
def test_local_minima(signal: list[float], expected: list[int]) -> None:
    assert metrics.local_minima(np.array(signal, dtype=float)).tolist() == expected


def test_motion_beats_fall_where_motion_stops() -> None:
    poses = stop_on_beats(period=12, n=120)
    np.testing.assert_array_equal(
        metrics.motion_beats(poses, FPS), [12, 24, 36, 48, 60, 72, 84, 96, 108]
    )


@pytest.mark.parametrize(
    ("shift", "expected"),
    [
        (0, 1.0),  # stops on every beat
        (1, math.exp(-(0.04**2) / (2 * 0.05**2))),  # one frame (40 ms) late
        (2, math.exp(-(0.08**2) / (2 * 0.05**2))),
        (6, math.exp(-(0.24**2) / (2 * 0.05**2))),  # half a beat off
    ],
)
def test_beat_alignment_of_motion_that_stops_on_beats(shift: int, expected: float) -> None:
    poses = stop_on_beats(period=12, n=132)
    music = np.arange(12, 120, 12) + shift
    motion = metrics.motion_beats(poses, FPS)
    assert metrics.beat_alignment(music, motion, FPS) == pytest.approx(expected, rel=1e-9)


def test_beat_alignment_without_music_beats_is_nan() -> None:
    assert math.isnan(metrics.beat_alignment(np.array([]), np.array([3]), FPS))


def test_music_beats_read_the_beat_dimension() -> None:
    feats = np.zeros((10, 4), dtype=np.float32)
    feats[[2, 7], 3] = 1.0
    feats[5, 2] = 1.0  # another dimension
    assert metrics.music_beats(feats, beat_index=3).tolist() == [2, 7]


def test_gaussian_smooth_keeps_constants_and_mass() -> None:
    np.testing.assert_allclose(metrics.gaussian_smooth(np.full(20, 3.0), 2.0), 3.0)
    spike = np.zeros(41)
    spike[20] = 1.0
    out = metrics.gaussian_smooth(spike, 2.0)
    assert out.sum() == pytest.approx(1.0)
    assert out.argmax() == 20


def test_kinetic_features_of_constant_velocity() -> None:
    poses = travel(np.full(100, 0.02), j=5)  # 0.02 per frame = 0.5 per second along x
    feats = metrics.kinetic_features(poses, FPS, window_s=2.0, hop_s=1.0)
    assert feats.shape == (3, 20)
    np.testing.assert_allclose(feats[:, :5], 0.5)  # mean speed
    np.testing.assert_allclose(feats[:, 5:], 0.0, atol=1e-9)  # spread, acceleration, vertical


def test_geometric_features_of_still_pose() -> None:
    poses = still(t=200)
    feats = metrics.geometric_features(poses, DWM23, FPS)
    ends = metrics.end_points(DWM23)
    n_pairs = len(ends) * (len(ends) - 1) // 2
    assert feats.shape == (3, 2 * n_pairs)
    np.testing.assert_allclose(feats[:, n_pairs:], 0.0, atol=1e-12)
    a, b = poses[0, ends[0]], poses[0, ends[1]]
    assert feats[0, 0] == pytest.approx(np.linalg.norm(a - b))


@pytest.mark.parametrize(
    ("skeleton", "expected"),
    [(DWM23, [0, 1, 6, 10, 11, 15, 19, 20, 2]), (COCO18, [4, 7, 10, 13, 16, 17, 1])],
)
def test_end_points(skeleton, expected: list[int]) -> None:
    assert metrics.end_points(skeleton) == expected


def test_sqrtm_psd_squares_back() -> None:
    a = np.random.default_rng(4).normal(size=(6, 6))
    psd = a @ a.T
    root = metrics.sqrtm_psd(psd)
    np.testing.assert_allclose(root @ root, psd, atol=1e-9)


def test_frechet_distance_of_identical_sets_is_zero() -> None:
    x = np.random.default_rng(5).normal(size=(200, 8))
    assert metrics.frechet_distance(x, x) == pytest.approx(0.0, abs=1e-7)


def test_frechet_distance_of_shifted_gaussians_is_shift_squared() -> None:
    x = np.random.default_rng(6).normal(size=(300, 5)) @ np.diag([1, 2, 3, 0.5, 1])
    shift = np.array([1.0, -2.0, 0.5, 0.0, 3.0])
    assert metrics.frechet_distance(x, x + shift) == pytest.approx(shift @ shift, rel=1e-6)


def test_frechet_distance_of_scaled_spread() -> None:
    # 1D: variances 2 and 8 -> (sqrt 2 - sqrt 8)^2 = 2
    assert metrics.frechet_distance(
        np.array([[-1.0], [1.0]]), np.array([[-2.0], [2.0]])
    ) == pytest.approx(2.0)


def test_frechet_distance_rejects_mismatched_features() -> None:
    with pytest.raises(ValueError, match="feature sets"):
        metrics.frechet_distance(np.zeros((3, 2)), np.zeros((3, 4)))


def test_normalise_like_uses_reference_statistics() -> None:
    ref = np.array([[0.0, 1.0], [2.0, 1.0]])
    ref_n, other_n = metrics.normalise_like(ref, np.array([[4.0, 3.0]]))
    np.testing.assert_allclose(ref_n, [[-1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(other_n, [[3.0, 2.0]])


def test_diversity() -> None:
    assert metrics.diversity(np.array([[0.0, 0.0], [3.0, 4.0]])) == pytest.approx(5.0)
    assert metrics.diversity(np.array([[0.0], [1.0], [3.0]])) == pytest.approx(2.0)
    assert math.isnan(metrics.diversity(np.zeros((1, 3))))


def test_bone_length_error() -> None:
    truth = still(t=10)
    assert metrics.bone_length_error(truth, truth, DWM23) == pytest.approx(0.0)
    assert metrics.bone_length_error(truth * 1.1, truth, DWM23) == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("power", "expected"),
    [(1, 0.0), (2, 0.0), (3, 6.0)],  # x = t^3 (t in seconds) has jerk 6
)
def test_jitter_is_mean_jerk(power: int, expected: float) -> None:
    t = np.arange(30) / FPS
    poses = np.zeros((30, 2, 3))
    poses[:, :, 2] = (t**power)[:, None]
    assert metrics.jitter(poses, FPS) == pytest.approx(expected, abs=1e-6)


def test_bad_shape_is_value_error() -> None:
    with pytest.raises(ValueError, match=r"\(T, J, D\)"):
        metrics.m1(np.zeros((4, 3)))


@pytest.mark.parametrize(
    ("x", "expected"),
    [([10.0, 30.0, 20.0], [1.0, 3.0, 2.0]), ([5.0, 5.0, 1.0, 7.0], [2.5, 2.5, 1.0, 4.0])],
)
def test_ranks(x: list[float], expected: list[float]) -> None:
    assert metrics.ranks(np.array(x)).tolist() == expected


@pytest.mark.parametrize(
    ("score", "label", "rho", "tau", "acc"),
    [
        ([1, 2, 3, 4], [1, 2, 3, 4], 1.0, 1.0, 1.0),
        ([4, 3, 2, 1], [1, 2, 3, 4], -1.0, -1.0, 0.0),
        ([1, 1, 1, 1], [1, 2, 3, 4], float("nan"), float("nan"), 0.5),
        ([1, 3, 2, 4], [1, 2, 3, 4], 0.8, 4 / 6, 5 / 6),
        ([1, 2, 3, 4], [0, 0, 1, 1], math.sqrt(0.8), 4 / math.sqrt(24), 1.0),
    ],
)
def test_rank_agreement(score, label, rho: float, tau: float, acc: float) -> None:
    s, lab = np.array(score, float), np.array(label, float)
    assert metrics.spearman(s, lab) == pytest.approx(rho, nan_ok=True)
    assert metrics.kendall_tau(s, lab) == pytest.approx(tau, nan_ok=True)
    assert metrics.pairwise_accuracy(s, lab) == pytest.approx(acc)
