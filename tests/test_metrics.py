"""The paper's trajectory metrics: hand-computed values, zeros, invariances and TCC."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from workers.evaluation.metrics import trajectory_errors

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def rz(deg: float) -> np.ndarray:
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


def random_trajectory(seed: int, frames: int = 30):
    rng = np.random.default_rng(seed)
    rotvecs = np.cumsum(rng.normal(scale=0.05, size=(frames, 3)), axis=0)
    rotations = Rotation.from_rotvec(rotvecs).as_matrix()
    translations = np.cumsum(rng.normal(scale=0.01, size=(frames, 3)), axis=0) + np.array([0, 0, 0.6])
    return rotations, translations


def test_three_frame_example_by_hand():
    r_gt = np.stack([rz(0), rz(10), rz(30)])
    r_pred = np.stack([rz(0), rz(5), rz(20)])
    t_gt = np.array([[0.0, 0, 0], [1, 0, 0], [3, 0, 0]])
    t_pred = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    errors = trajectory_errors(r_pred, t_pred, r_gt, t_gt)
    # Rotations: the first frames already agree. Per-frame errors 0, 5, 10 deg; steps 10, 20 vs 5, 15 deg.
    assert errors.are_deg == pytest.approx(5.0)
    assert errors.rre_deg == pytest.approx(5.0)
    # Translations: the best similarity maps x -> 1.5 x - 1/6, so the aligned prediction is
    # (-1/6, 4/3, 17/6): residuals (-1/6, 1/3, -1/6) and steps (1.5, 1.5) against (1, 2).
    assert errors.ate == pytest.approx(math.sqrt((1 / 36 + 1 / 9 + 1 / 36) / 3))
    assert errors.rte == pytest.approx(0.5)
    # Two steps always correlate perfectly along an axis that moves: z for rotation. The aligned
    # translation steps are constant, so TCC_T has no defined value.
    assert errors.tcc_r == pytest.approx(1.0)
    assert math.isnan(errors.tcc_t)
    assert errors.frames == 3


def test_rotation_alignment_removes_an_object_frame_offset():
    r_gt = np.stack([rz(0), rz(10), rz(30)])
    offset = Rotation.from_euler("xyz", [40, -20, 70], degrees=True).as_matrix()
    errors = trajectory_errors(r_gt @ offset, np.zeros((3, 3)) + [[0, 0, 1]], r_gt, np.zeros((3, 3)) + [[0, 0, 1]])
    assert errors.are_deg == pytest.approx(0.0, abs=1e-6) and errors.rre_deg == pytest.approx(0.0, abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(seeds)
def test_metrics_are_zero_on_identical_trajectories(seed):
    r, t = random_trajectory(seed)
    errors = trajectory_errors(r, t, r, t)
    for value in (errors.rre_deg, errors.are_deg, errors.rte, errors.ate):
        assert value == pytest.approx(0.0, abs=1e-6)
    assert errors.tcc_r == pytest.approx(1.0) and errors.tcc_t == pytest.approx(1.0)


@settings(max_examples=40, deadline=None)
@given(seeds, seeds, st.floats(0.05, 20.0))
def test_metrics_are_invariant_to_a_global_transform_and_scale(seed, seed_g, scale):
    r_gt, t_gt = random_trajectory(seed)
    rng = np.random.default_rng(seed_g)
    r_pred = r_gt @ Rotation.from_rotvec(rng.normal(size=3) * 0.3).as_matrix()
    r_pred = r_pred @ Rotation.from_rotvec(rng.normal(scale=0.02, size=(len(r_gt), 3))).as_matrix()
    t_pred = t_gt + rng.normal(scale=0.005, size=t_gt.shape)
    reference = trajectory_errors(r_pred, t_pred, r_gt, t_gt)
    object_frame = Rotation.random(random_state=seed_g).as_matrix()
    camera = Rotation.random(random_state=(seed_g + 1) % 2**32).as_matrix()
    moved = trajectory_errors(r_pred @ object_frame, scale * t_pred @ camera.T + rng.normal(size=3), r_gt, t_gt)
    for name in ("rre_deg", "are_deg", "rte", "ate", "tcc_r", "tcc_t"):
        assert getattr(moved, name) == pytest.approx(getattr(reference, name), rel=1e-6, abs=1e-8), name


@settings(max_examples=40, deadline=None)
@given(seeds, st.floats(0.1, 3.0))
def test_tcc_is_one_against_a_scaled_copy(seed, scale):
    r_gt, t_gt = random_trajectory(seed)
    rotvecs = Rotation.from_matrix(r_gt).as_rotvec()
    steps = np.diff(rotvecs, axis=0, prepend=np.zeros((1, 3)))
    r_small = Rotation.from_rotvec(np.outer(np.arange(30), [0.01, 0.02, -0.015]) + 0 * steps).as_matrix()
    r_scaled = Rotation.from_rotvec(np.outer(np.arange(30), [0.01, 0.02, -0.015]) * scale).as_matrix()
    rng = np.random.default_rng(seed)
    t_pred = t_gt * scale
    errors = trajectory_errors(r_scaled, t_pred, r_small, t_gt)
    assert errors.tcc_t == pytest.approx(1.0)
    # A constant-velocity rotation has constant steps: perturb the speed to give TCC_R something to correlate.
    speeds = 1.0 + 0.5 * np.sin(np.arange(30) / 3.0) + 0.1 * rng.uniform(size=30)
    angles = np.cumsum(speeds)[:, None] * np.array([0.01, 0.02, -0.015])
    errors = trajectory_errors(
        Rotation.from_rotvec(angles * scale).as_matrix(), t_gt, Rotation.from_rotvec(angles).as_matrix(), t_gt
    )
    assert errors.tcc_r == pytest.approx(1.0)


def test_mismatched_lengths_are_an_error():
    r, t = random_trajectory(0)
    with pytest.raises(ValueError, match="same non-zero length"):
        trajectory_errors(r[:5], t[:5], r, t)
