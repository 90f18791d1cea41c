"""Re-anchoring removes drift without jumps and only as far as its evidence allows; the per-frame confidence
follows the evidence; smoothing has no lag and keeps constant velocity."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workers.compose.confidence import frame_confidence, pair_variances, summarise
from workers.evaluation.metrics import are_deg
from workers.geometry.anchoring import DirectEvidence, apply_corrections, gate, reanchor, segments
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


def evidence(**overrides) -> DirectEvidence:
    values = dict(
        object_ok=True,
        hand_ok=True,
        icp_fitness=1.0,
        icp_residual=0.05,
        alpha=0.5,
        observability=0.95,
        blind_axis=np.array([0.0, 0.0, 1.0]),
        cue_angle_deg=2.0,
        articulation=0.02,
    )
    return DirectEvidence(**{**values, **overrides})


def rotvec_deg(*degrees: float) -> np.ndarray:
    return Rotation.from_rotvec(np.radians(degrees)).as_matrix()


def test_the_spin_icp_cannot_see_is_not_corrected_from_icp_alone():
    """A can's spin about its axis leaves its cloud unchanged: ICP's claim of a 20-degree spin is not applied,
    the part of the correction about the other axes is."""
    blind = evidence(alpha=0.0, hand_ok=False, observability=0.3)
    kept, weight, reason = gate(np.eye(3), rotvec_deg(4.0, 0.0, 20.0), 40.0, blind)
    assert abs(np.degrees(kept[2])) < 1e-9 and np.degrees(kept[0]) == pytest.approx(4.0 * weight, rel=1e-3)
    assert 0.5 < weight < 1.0 and "cannot see" in reason
    seen = evidence(alpha=0.0, hand_ok=False, observability=0.9)
    kept, _, reason = gate(np.eye(3), rotvec_deg(4.0, 0.0, 20.0), 40.0, seen)
    assert np.degrees(kept[2]) > 10.0 and reason == "applied", "an object whose turn ICP sees is corrected"


def test_an_injected_drift_is_still_removed_through_the_gate():
    truth = true_motion(60)
    drift_step = Rotation.from_rotvec(np.radians([0.0, 1.2, 0.9])).as_matrix()  # 1.5 deg per frame
    chained = [truth[0]]
    for k in range(59):
        chained.append(drift_step @ truth[k + 1] @ truth[k].T @ chained[-1])
    chained = np.stack(chained)
    variances = pair_variances(*[np.ones(59, bool)] * 2, np.full(59, 0.5), np.full(59, 2.0), np.full(59, 0.95))
    corrections = []
    for s, e in segments(60, 6):
        kept, weight, reason = gate(chained[e] @ chained[s].T, truth[e] @ truth[s].T, variances[s:e].sum(), evidence())
        assert reason == "applied" and weight > 0.6
        corrections.append((s, e, kept))
    corrected = apply_corrections(chained, corrections)
    assert are_deg(truth, chained) > 20.0 and are_deg(truth, corrected) < 0.3 * are_deg(truth, chained)


def test_a_wrong_direct_estimate_is_rejected_and_its_segment_left_as_chained():
    """ICP locked onto a turned copy: a 40-degree error in one direct estimate is rejected with its reason."""
    truth = true_motion(30, seed=2)
    variances = pair_variances(*[np.ones(29, bool)] * 2, np.full(29, 0.5), np.full(29, 2.0), np.full(29, 0.95))
    wrong = rotvec_deg(0.0, 40.0, 0.0) @ truth[12] @ truth[6].T
    kept, weight, reason = gate(truth[12] @ truth[6].T, wrong, variances[6:12].sum(), evidence())
    assert weight == 0.0 and not kept.any() and reason.startswith("rejected: 40.0 deg is beyond")
    none = evidence(object_ok=False, hand_ok=False)
    assert gate(np.eye(3), rotvec_deg(0, 5, 0), 30.0, none)[1:] == (0.0, "rejected: no cue in the direct estimate")


def test_confidence_falls_where_evidence_is_missing_and_names_the_cause():
    frames = 40
    obj_ok, hand_ok = np.ones(frames - 1, bool), np.ones(frames - 1, bool)
    obj_ok[10:20] = False  # the mask is lost for ten frames
    variances = pair_variances(obj_ok, hand_ok, np.full(frames - 1, 0.5), np.full(frames - 1, 2.0), np.ones(frames - 1))
    spans = [(s, e, 0.8) for s, e in segments(frames, 6)]
    anchored = frame_confidence(variances, spans)
    assert anchored.sigma_deg[0] == 0.0 and anchored.cause[0] == ""
    ends = [e for _, e, _ in spans]
    assert np.all(np.diff(anchored.sigma_deg[ends]) > 0), (
        "absolute error (aligned at frame 0) accumulates anchor by anchor"
    )
    assert anchored.cause[18] == "mask lost" and anchored.cause[8] == "drift"
    clean = pair_variances(hand_ok, hand_ok, np.full(frames - 1, 0.5), np.full(frames - 1, 2.0), np.ones(frames - 1))
    kept = frame_confidence(clean, spans)
    rejected = frame_confidence(clean, [(s, e, 0.0 if s == 24 else w) for s, e, w in spans])
    assert rejected.cause[30] == "anchor rejected" and rejected.confidence[30] < kept.confidence[30]
    unanchored = frame_confidence(variances, [])
    assert np.all(unanchored.sigma_deg[1:] >= anchored.sigma_deg[1:] - 1e-9), "an applied anchor removes variance"
    share, longest = summarise(np.array([0.9, 0.8, 0.2, 0.7, 0.6, 0.6, 0.1]))
    assert share == pytest.approx(5 / 7) and longest == 3
