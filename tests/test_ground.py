"""Feet on the floor (model.ground): the lowest foot stays within centimetres of y = 0, on the
data's dances and on generated ones, with no visible jump of the body."""

from __future__ import annotations

import json

import numpy as np
import pytest

from livedance.model import DEFAULT_MODEL
from livedance.model.ground import FOOT_JOINTS, Grounder, foot_heights
from livedance.skeleton import COCO18, DWM23

FPS = 25.0
# the shipped default, the sampling LSTM-SA, at its default temperature and seed
MODEL = DEFAULT_MODEL
MEDIAN_M, P90_M = 0.03, 0.08  # the limits on the lowest foot's height above the floor
STEP_M = 0.025  # most the floor may move in one frame (0.6 m/s): no visible jump


def _check_grounded(joints: np.ndarray, raw: np.ndarray, grounded: np.ndarray) -> None:
    h = foot_heights(DWM23, joints, grounded)
    assert np.median(h) <= MEDIAN_M and np.percentile(h, 90) <= P90_M, (
        np.median(h),
        np.percentile(h, 90),
    )
    assert h.min() >= -1e-5  # no foot goes through the floor
    shift = raw[:, 1] - grounded[:, 1]  # the floor the grounder followed
    assert np.abs(np.diff(shift)).max() <= STEP_M
    np.testing.assert_array_equal(grounded[:, [0, 2]], raw[:, [0, 2]])  # travel untouched


@pytest.mark.parametrize("name", ["DANCE_C_4", "DANCE_R_3", "DANCE_T_5", "DANCE_W_31"])
def test_real_dances_are_grounded(dwm_dir, name):
    sk = json.loads((dwm_dir / name / "skeletons.json").read_text())
    joints = np.asarray(sk["skeletons"], np.float32) * 0.01
    root = np.asarray(sk["center"], np.float32) * 0.01
    before = foot_heights(DWM23, joints, root)
    grounded = Grounder(DWM23, FPS).run(joints, root)
    _check_grounded(joints, root, grounded)
    # the data's own floor wanders (that is why): these sequences float or sink by > 2 cm
    assert abs(np.median(before)) > 0.02 or np.percentile(before, 90) > P90_M


def test_generated_dance_is_grounded(song):
    """The shipped model on a real song: its root floats 11-22 cm up; grounded, it stands."""
    from livedance.data.cache import cached_features
    from livedance.model.dancer import load_dancer

    dancer = load_dancer(MODEL)
    feats = cached_features(song, dancer.feature_config)[: int(60 * FPS)]
    joints, root = dancer.generate(feats)
    grounded = Grounder(DWM23, FPS).run(joints, root)
    _check_grounded(joints, root, grounded)
    # the root's height is now its height above the floor: about the pelvis' (0.8-1.1 m)
    assert 0.7 < np.median(grounded[:, 1]) < 1.15


def test_replay_writes_grounded_poses(song):
    from livedance.model.dancer import load_dancer
    from livedance.run.replay import replay_song

    pf = replay_song(song, load_dancer(MODEL), start=30, duration=20, progress=False).poses
    h = foot_heights(DWM23, pf.poses, pf.root)
    assert np.median(h) <= MEDIAN_M and np.percentile(h, 90) <= P90_M


def test_a_dropped_floor_is_followed_at_once_a_raised_one_smoothly():
    pose = np.zeros((23, 3), np.float32)
    pose[[DWM23.index(n) for n in FOOT_JOINTS], 1] = -0.9
    g = Grounder(DWM23, FPS)
    assert g.step(pose, np.array([0, 1.0, 0]))[1] == pytest.approx(0.9)
    assert g.step(pose, np.array([0, 0.8, 0]))[1] == pytest.approx(0.9)  # never below the floor
    heights = [g.step(pose, np.array([0, 1.0, 0]))[1] for _ in range(50)]  # floor rises 0.2 m
    assert (
        heights[0] > 0.9
        and np.all(np.diff(heights) < 0)
        and heights[-1] == pytest.approx(0.9, abs=0.01)
    )
    assert max(heights) - 0.9 <= 0.2 and np.abs(np.diff(heights)).max() <= 0.2 * 0.2
    g.reset()
    assert g.step(pose, np.array([0, 2.0, 0]))[1] == pytest.approx(0.9)


def test_2d_skeletons_pass_through():
    g = Grounder(COCO18, FPS)
    assert g.step(np.zeros((18, 2)), None) is None and not g.active
