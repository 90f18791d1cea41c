"""Re-anchoring removes drift without jumps; smoothing has no lag and keeps constant velocity."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workers.evaluation.metrics import are_deg
from workers.geometry.anchoring import reanchor, segments
from workers.geometry.rotations import matrix_to_quat, quat_to_matrix, rotation_angle
from workers.geometry.smoothing import moving_average, smooth_quaternions


def true_motion(frames: int, seed: int = 0) -> np.ndarray:
    rates = np.random.default_rng(seed).normal(scale=0.04, size=(frames, 3))
    return Rotation.from_rotvec(np.cumsum(rates, axis=0)).as_matrix()


def test_segments_cover_the_video_every_k_frames():
    assert segments(20, 8) == [(0, 8), (8, 16), (16, 19)]
    assert segments(20, 0) == [] and segments(1, 8) == []


def test_anchoring_removes_an_injected_slow_drift_without_jumps():
    truth = true_motion(60)
    drift_step = Rotation.from_rotvec([0.0, 0.004, 0.003]).as_matrix()  # about 0.29 deg per frame
    chained = [truth[0]]
    for k in range(59):
        chained.append(drift_step @ truth[k + 1] @ truth[k].T @ chained[-1])
    chained = np.stack(chained)
    anchors = [(s, e, truth[e] @ truth[s].T) for s, e in segments(60, 8)]
    corrected, angles = reanchor(chained, anchors)
    before, after = are_deg(truth, chained), are_deg(truth, corrected)
    assert before > 5.0 and after < 0.1 * before
    assert np.allclose(angles, np.radians(0.286) * np.array([8, 8, 8, 8, 8, 8, 8, 3]), rtol=0.05)
    steps = rotation_angle(np.swapaxes(corrected[:-1], -1, -2) @ corrected[1:])
    true_steps = rotation_angle(np.swapaxes(truth[:-1], -1, -2) @ truth[1:])
    assert np.abs(steps - true_steps).max() < np.radians(0.35)


def test_exact_anchors_change_nothing_and_misordered_ones_are_refused():
    truth = true_motion(20, seed=1)
    same, angles = reanchor(truth, [(s, e, truth[e] @ truth[s].T) for s, e in segments(20, 5)])
    assert np.allclose(same, truth, atol=1e-9) and np.allclose(angles, 0.0, atol=1e-7)
    with pytest.raises(ValueError, match="ordered"):
        reanchor(truth, [(5, 10, np.eye(3)), (2, 6, np.eye(3))])


def test_smoothing_keeps_constant_velocity_in_the_interior_and_has_no_lag():
    frames = 40
    t = np.linspace(0, 1, frames)[:, None] * np.array([0.3, -0.1, 0.2]) + [0.0, 0.0, 0.5]
    rotations = Rotation.from_rotvec(np.linspace(0, 1.2, frames)[:, None] * np.array([0.0, 0.6, 0.8])).as_matrix()
    q = matrix_to_quat(rotations)
    assert np.allclose(moving_average(t, 7), t, atol=1e-12)
    smoothed = quat_to_matrix(smooth_quaternions(q, 7))
    assert np.degrees(rotation_angle(np.swapaxes(smoothed, -1, -2) @ rotations)).max() < 1e-6

    noisy = t + np.random.default_rng(0).normal(scale=0.01, size=t.shape)
    assert np.abs(moving_average(noisy, 7) - t).mean() < 0.6 * np.abs(noisy - t).mean()
