"""Feet on the floor (model.ground): the lowest foot stays within centimetres of y = 0, on the
data's dances and on generated ones, with no visible jump of the body, and a leg bends to hold
a foot that would go through the floor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from livedance.model import DEFAULT_MODEL
from livedance.model.ground import DROP_M, Grounder, foot_heights, hold_leg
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
    g = Grounder(DWM23, FPS)
    held, grounded = g.run(joints, root)
    _check_grounded(held, root, grounded)
    # the data's floor sinks slowly: a leg is seldom bent (1% of frames), its knee by < 3 cm
    assert g.held <= 0.01 * len(joints) and np.abs(held - joints).max() <= 0.03
    # the data's own floor wanders (that is why): these sequences float or sink by > 2 cm
    assert abs(np.median(before)) > 0.02 or np.percentile(before, 90) > P90_M


@pytest.mark.parametrize("genre", [None, "C", "W"])
def test_generated_dance_is_grounded(song, genre):
    """The shipped model on a real song: its root floats 11-22 cm up; grounded, it stands; also
    with the song's genre (a cha-cha) or another set by hand (``--genre``)."""
    from livedance.data.cache import cached_features
    from livedance.model.dancer import load_dancer

    dancer = load_dancer(MODEL)
    dancer.fixed_genre = genre
    feats = cached_features(song, dancer.feature_config)[: int(60 * FPS)]
    joints, root = dancer.generate(feats)
    held, grounded = Grounder(DWM23, FPS).run(joints, root)
    _check_grounded(held, root, grounded)
    # the root's height is now its height above the floor: about the pelvis' (0.8-1.1 m)
    assert 0.7 < np.median(grounded[:, 1]) < 1.15


def test_replay_writes_grounded_poses(song):
    from livedance.model.dancer import load_dancer
    from livedance.run.replay import replay_song

    pf = replay_song(song, load_dancer(MODEL), start=30, duration=20, progress=False).poses
    h = foot_heights(DWM23, pf.poses, pf.root)
    assert np.median(h) <= MEDIAN_M and np.percentile(h, 90) <= P90_M


def _standing() -> np.ndarray:
    """A pose standing straight, root-relative: hips 10 cm below the root, feet 0.9 m below."""
    pose = np.zeros((23, 3), np.float32)
    for side, x in (("r", -0.1), ("l", 0.1)):
        for name, point in (("hip", (x, -0.1, 0.0)), ("knee", (x, -0.5, 0.03)),
                            ("ankle", (x, -0.85, 0.0)), ("heel", (x, -0.9, -0.05)),
                            ("toe", (x, -0.9, 0.15))):  # fmt: skip
            pose[DWM23.index(f"{name}_{side}")] = point
    return pose


def test_a_lower_foot_moves_the_floor_down_a_centimetre_a_frame_its_leg_holding_it():
    pose = _standing()
    g = Grounder(DWM23, FPS)
    assert g.step(pose, np.array([0, 1.0, 0]))[1][1] == pytest.approx(0.9)
    joints, root = g.step(pose, np.array([0, 1.0 - 0.005, 0]))  # down 5 mm: followed at once
    assert root[1] == pytest.approx(0.9) and joints is pose and g.held == 0
    floors, lifts = [], []
    for _ in range(10):  # the whole body drops 5 cm in a frame and stays there
        joints, root = g.step(pose, np.array([0, 0.945, 0]))
        floors.append(0.945 - root[1])  # the floor the grounder follows
        lifts.append(joints[DWM23.index("ankle_r"), 1] - pose[DWM23.index("ankle_r"), 1])
        h = foot_heights(DWM23, joints[None], root[None])[0]
        assert h == pytest.approx(0.0, abs=1e-5)  # held on the floor, not through it
    steps = -np.diff([0.095] + floors)
    np.testing.assert_allclose(steps, [DROP_M] * 5 + [0] * 5, atol=1e-5)
    np.testing.assert_allclose(lifts, [0.04, 0.03, 0.02, 0.01] + [0] * 6, atol=1e-5)
    assert g.held == 4  # 4.5 cm of drop at 1 cm a frame: the legs held the feet 4 frames


def test_a_raised_floor_is_followed_smoothly_and_reset_starts_again():
    pose = _standing()
    g = Grounder(DWM23, FPS)
    g.step(pose, np.array([0, 1.0, 0]))
    heights = [g.step(pose, np.array([0, 1.2, 0]))[1][1] for _ in range(50)]  # floor rises 0.2 m
    assert (
        heights[0] > 0.9
        and np.all(np.diff(heights) < 0)
        and heights[-1] == pytest.approx(0.9, abs=0.01)
    )
    assert max(heights) - 0.9 <= 0.2 and np.abs(np.diff(heights)).max() <= 0.2 * 0.2
    g.reset()
    assert g.step(pose, np.array([0, 2.0, 0]))[1][1] == pytest.approx(0.9)


def test_without_a_drop_limit_a_lower_foot_moves_the_floor_at_once():
    pose = _standing()
    g = Grounder(DWM23, FPS, drop=None)
    g.step(pose, np.array([0, 1.0, 0]))
    joints, root = g.step(pose, np.array([0, 0.8, 0]))
    assert root[1] == pytest.approx(0.9) and joints is pose and g.held == 0


@pytest.mark.parametrize("lift", [0.0, 0.03, 0.2])
def test_hold_leg_raises_the_foot_keeps_the_hip_and_the_bones(lift):
    pose = _standing()
    hip, knee = pose[DWM23.index("hip_r")], pose[DWM23.index("knee_r")]
    foot = pose[[DWM23.index(n) for n in ("ankle_r", "heel_r", "toe_r")]]
    knee2, foot2 = hold_leg(hip, knee, foot, lift)
    np.testing.assert_allclose(foot2 - foot, np.tile([0, lift, 0], (3, 1)), atol=1e-6)
    for a, b, a2, b2 in ((hip, knee, hip, knee2), (knee, foot[0], knee2, foot2[0])):
        assert np.linalg.norm(b2 - a2) == pytest.approx(np.linalg.norm(b - a), abs=1e-5)
    assert knee2[2] >= knee[2] - 1e-6  # the knee bends further forward, the way it bent
    assert knee2[0] == pytest.approx(hip[0], abs=1e-6) and np.isfinite(knee2).all()  # in the
    # leg's own plane (this leg lies in x = -0.1)


def test_hold_leg_out_of_reach_stops_at_the_legs_length():
    pose = _standing()
    hip, knee = pose[DWM23.index("hip_r")], pose[DWM23.index("knee_r")]
    foot = pose[[DWM23.index(n) for n in ("ankle_r", "heel_r", "toe_r")]]
    knee2, foot2 = hold_leg(hip, knee, foot, -0.5)  # a foot pulled down, beyond the leg
    l1, l2 = np.linalg.norm(knee - hip), np.linalg.norm(foot[0] - knee)
    assert np.linalg.norm(foot2[0] - hip) == pytest.approx(l1 + l2, abs=1e-4)
    assert np.linalg.norm(knee2 - hip) == pytest.approx(l1, abs=1e-4)


def test_2d_skeletons_pass_through():
    g = Grounder(COCO18, FPS)
    joints = np.zeros((18, 2))
    assert g.step(joints, None) == (joints, None) and not g.active
