"""Tests of livedance.model.rig: fixed bone lengths on generated poses, fitted from real data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from livedance.errors import CheckpointError
from livedance.model.checkpoint import load_checkpoint, save_checkpoint
from livedance.model.dancer import load_dancer
from livedance.model.rig import Rig, fit_rig
from livedance.skeleton import DWM23
from tests.test_checkpoint import make_checkpoint

RNG = np.random.default_rng(0)


@pytest.fixture(scope="module")
def real_poses(dwm_dir: Path) -> np.ndarray:
    from livedance.data.dwm import load_dwm_sequence
    from livedance.features import FeatureConfig

    seqs = [load_dwm_sequence(dwm_dir / n, FeatureConfig()) for n in ("DANCE_C_2", "DANCE_W_7")]
    return np.concatenate([s.poses for s in seqs])


@pytest.fixture(scope="module")
def rig(real_poses: np.ndarray) -> Rig:
    return fit_rig(DWM23, real_poses)


def tree_lengths(rig: Rig, joints: np.ndarray) -> np.ndarray:
    pts = DWM23.points(joints)
    return np.stack(
        [np.linalg.norm(pts[..., c, :] - pts[..., p, :], axis=-1) for p, c in rig.edges], -1
    )


def test_lengths_are_the_data_means_of_every_bone(rig: Rig, real_poses: np.ndarray) -> None:
    assert rig.n_edges == 24  # 21 bones + 6 edges to virtual members - 3 bones those close
    np.testing.assert_allclose(rig.lengths, tree_lengths(rig, real_poses).mean(0), rtol=1e-5)
    # every drawn bone of the skeleton, including the ones between virtual members
    fixed = DWM23.bone_lengths(rig.apply(real_poses[:500] + RNG.normal(0, 0.05, (500, 23, 3))))
    data_mean = DWM23.bone_lengths(real_poses).mean(0)
    assert np.abs(fixed - data_mean).max() < 2e-3  # metres; the data's own spread is cm
    assert fixed.std(0).max() < 1e-4  # rigid: the same length in every frame


def test_directions_and_root_are_kept_and_projection_is_idempotent(rig: Rig, real_poses) -> None:
    noisy = real_poses[:200] + RNG.normal(0, 0.03, (200, 23, 3))
    out = rig.apply(noisy)
    a, b = DWM23.points(noisy), DWM23.points(out)
    for p, c in rig.edges:
        da, db = a[:, c] - a[:, p], b[:, c] - b[:, p]
        cos = (da * db).sum(-1) / np.linalg.norm(da, axis=-1) / np.linalg.norm(db, axis=-1)
        assert cos.min() > 1 - 1e-6, DWM23.point_names[c]
    np.testing.assert_allclose(b[:, rig.root], a[:, rig.root], atol=1e-6)
    np.testing.assert_allclose(rig.apply(out), out, atol=1e-5)
    # joints outside the tree (hidden hand markers) keep their offset to their tree point
    for j, p in rig.attached:
        np.testing.assert_allclose(b[:, j] - b[:, p], a[:, j] - a[:, p], atol=1e-5)


def test_one_frame_equals_a_batch_and_degenerate_bones_stay_finite(rig: Rig, real_poses) -> None:
    batch = rig.apply(real_poses[:20])
    single = np.stack([rig.apply(f) for f in real_poses[:20]])
    np.testing.assert_array_equal(single, batch)
    collapsed = np.zeros((1, 23, 3))  # every bone of zero length: mean-pose directions
    out = rig.apply(collapsed)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(tree_lengths(rig, out)[0], rig.lengths, rtol=1e-5)
    with pytest.raises(ValueError, match="do not fit"):
        rig.apply(np.zeros((23, 2)))


def test_undetected_points_do_not_count_for_the_lengths(real_poses: np.ndarray) -> None:
    bad = real_poses[:300].copy()
    mask = np.ones(bad.shape[:2], bool)
    bad[::2, 9] += 5.0  # an ankle 5 m off in every other frame, marked undetected
    mask[::2, 9] = False
    clean = fit_rig(DWM23, real_poses[1:300:2])
    masked = fit_rig(DWM23, bad, mask)
    np.testing.assert_allclose(masked.lengths, clean.lengths, rtol=0.05)
    assert np.abs(fit_rig(DWM23, bad).lengths - clean.lengths).max() > 1.0


def rigged_checkpoint(tmp_path: Path, rig: Rig) -> Path:
    """b.pt: the small random model of a.pt (test_checkpoint's) saved with ``rig``."""
    src = load_checkpoint(make_checkpoint(tmp_path / "a.pt"))
    return save_checkpoint(
        tmp_path / "b.pt",
        src.model,
        skeleton=DWM23,
        feature_config=src.feature_config,
        norm=src.norm,
        rig=rig,
    )


def test_round_trip_through_a_checkpoint(tmp_path: Path, rig: Rig) -> None:
    path = rigged_checkpoint(tmp_path, rig)
    torch.load(path, weights_only=True)  # plain types only
    back = load_checkpoint(path).rig
    assert back is not None and back.edges == rig.edges and back.attached == rig.attached
    np.testing.assert_array_equal(back.lengths, rig.lengths)
    assert load_checkpoint(tmp_path / "a.pt").rig is None  # older checkpoints: no rig

    raw = torch.load(path, weights_only=True)
    raw["rig"]["edges"] = raw["rig"]["edges"][1:]  # a child before its parent
    torch.save(raw, tmp_path / "c.pt")
    with pytest.raises(CheckpointError, match="c.pt"):
        load_checkpoint(tmp_path / "c.pt")


def test_dancer_holds_generated_bones_to_the_rig(tmp_path: Path, rig: Rig) -> None:
    path = rigged_checkpoint(tmp_path, rig)
    feats = RNG.normal(size=(40, 28)).astype(np.float32)
    rigid = load_dancer(path)
    joints, _ = rigid.generate(feats)
    np.testing.assert_allclose(
        tree_lengths(rig, joints), np.broadcast_to(rig.lengths, (40, 24)), rtol=1e-4
    )
    rigid.reset()
    stepped = np.stack([rigid.step(f)[0] for f in feats])
    np.testing.assert_allclose(stepped, joints, atol=1e-5)
    loose, _ = load_dancer(path, rigid=False).generate(feats)
    assert tree_lengths(rig, loose).std(0).max() > 1e-3  # random weights stretch bones


def test_the_torch_rig_is_the_rig_and_has_a_gradient(rig: Rig, real_poses) -> None:
    rng = np.random.default_rng(0)
    noisy = real_poses[:20] + 0.05 * rng.normal(size=real_poses[:20].shape)
    x = torch.tensor(noisy, dtype=torch.float64, requires_grad=True)
    out = rig.apply_torch(x)
    np.testing.assert_allclose(out.detach().numpy(), rig.apply(noisy), atol=1e-5)
    out[..., 1].min().backward()  # the lowest point, as the floor term takes it
    assert torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0
