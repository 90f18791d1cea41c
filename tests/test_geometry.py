"""Property tests of the geometry core: Procrustes, ICP, SLERP, smoothing and Umeyama."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from workers.geometry.alignment import umeyama
from workers.geometry.icp import ICPParams, icp_relative_rotation
from workers.geometry.procrustes import weighted_procrustes
from workers.geometry.rotations import (
    matrix_to_quat,
    quat_to_matrix,
    rotation_angle,
    slerp,
    torch_matrix_to_quat,
    torch_quat_to_matrix,
    torch_slerp,
)
from workers.geometry.smoothing import average_quaternions, moving_average, smooth_quaternions

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def random_rotation(seed: int, max_deg: float = 180.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = np.radians(rng.uniform(0, max_deg))
    return Rotation.from_rotvec(axis * angle).as_matrix()


def hand_like_joints(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(scale=0.04, size=(21, 3)) + np.array([0.0, 0.0, 0.5])


@settings(max_examples=60, deadline=None)
@given(seeds, seeds)
def test_procrustes_recovers_rotation_from_noise_free_joints(seed_r, seed_j):
    r = random_rotation(seed_r)
    joints_i = hand_like_joints(seed_j)
    shift = np.array([0.1, -0.2, 0.3])
    joints_j = (joints_i - joints_i[0]) @ r.T + joints_i[0] + shift
    weights = np.random.default_rng(seed_j).uniform(0.1, 1.0, size=21)
    estimate = weighted_procrustes(
        torch.tensor(joints_i[None]), torch.tensor(joints_j[None]), torch.tensor(weights[None])
    )
    assert np.degrees(rotation_angle(r.T @ estimate[0].numpy())) < 1e-4, "exact up to the stabilising term"


def test_procrustes_uses_the_weights():
    joints_i = hand_like_joints(1)
    rotated = (joints_i - joints_i[0]) @ random_rotation(2).T + joints_i[0]
    articulated = rotated.copy()
    articulated[10:] = joints_i[10:]
    weights = np.zeros(21)
    weights[:10] = 1.0
    estimate = weighted_procrustes(
        torch.tensor(joints_i[None]), torch.tensor(articulated[None]), torch.tensor(weights[None])
    )
    assert np.degrees(rotation_angle(random_rotation(2).T @ estimate[0].numpy())) < 1e-4
    uniform = weighted_procrustes(torch.tensor(joints_i[None]), torch.tensor(articulated[None]))
    assert np.degrees(rotation_angle(random_rotation(2).T @ uniform[0].numpy())) > 1.0


@pytest.mark.parametrize("case", ["collinear", "zero_weights", "all_at_anchor", "one_joint_weighted"])
def test_procrustes_is_stable_on_degenerate_input(case):
    joints = torch.tensor(hand_like_joints(3)[None].repeat(2, axis=0))
    weights = torch.rand(2, 21, dtype=torch.float64)
    if case == "collinear":
        line = torch.linspace(0, 0.1, 21, dtype=torch.float64)[:, None] * torch.tensor(
            [1.0, 2.0, 0.5], dtype=torch.float64
        )
        joints = line[None].repeat(2, 1, 1)
    elif case == "zero_weights":
        weights = torch.zeros(2, 21, dtype=torch.float64)
    elif case == "all_at_anchor":
        joints = torch.zeros(2, 21, 3, dtype=torch.float64)
    else:
        weights = torch.zeros(2, 21, dtype=torch.float64)
        weights[:, 5] = 1.0
    target = joints.clone() + 0.01 * torch.randn_like(joints)
    joints.requires_grad_(True)
    weights.requires_grad_(True)
    rotation = weighted_procrustes(joints, target, weights)
    identity = torch.eye(3, dtype=torch.float64).expand(2, 3, 3)
    assert torch.allclose(rotation.transpose(-1, -2) @ rotation, identity, atol=1e-9)
    assert torch.allclose(torch.linalg.det(rotation), torch.ones(2, dtype=torch.float64))
    rotation.sum().backward()
    assert torch.isfinite(joints.grad).all() and torch.isfinite(weights.grad).all()


def test_procrustes_gradient_matches_finite_differences():
    joints_i = torch.tensor(hand_like_joints(4)[None])
    joints_j = torch.tensor(((hand_like_joints(4) - hand_like_joints(4)[0]) @ random_rotation(5, 40).T)[None])
    weights = torch.rand(1, 21, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda w: weighted_procrustes(joints_i, joints_j + 0.005, w), (weights,))


def asymmetric_cloud(seed: int, n: int = 2000) -> np.ndarray:
    """Points on the surface of a box with a handle-like bump: no rotational symmetry."""
    rng = np.random.default_rng(seed)
    size = np.array([0.08, 0.05, 0.15])
    pts = rng.uniform(-0.5, 0.5, size=(n, 3)) * size
    face = rng.integers(0, 3, size=n)
    pts[np.arange(n), face] = np.sign(rng.uniform(-1, 1, size=n)) * size[face] / 2
    bump = rng.normal(scale=0.01, size=(n // 4, 3)) + np.array([0.05, 0.0, 0.05])
    return np.concatenate([pts, bump])


@settings(max_examples=25, deadline=None)
@given(seeds, seeds)
def test_icp_recovers_a_known_rotation(seed_r, seed_c):
    rotation = random_rotation(seed_r, max_deg=15.0)
    source = asymmetric_cloud(seed_c)
    target = source @ rotation.T + np.array([0.3, -0.1, 0.6])
    result = icp_relative_rotation(source, target, ICPParams(voxel_ratio=0.0, max_iterations=60))
    assert result.status == "ok"
    assert np.degrees(rotation_angle(rotation.T @ result.rotation)) < 0.5


def test_icp_with_too_few_points_says_so():
    result = icp_relative_rotation(np.zeros((5, 3)), np.ones((500, 3)))
    assert result.status == "too_few_points" and result.rotation is None
    result = icp_relative_rotation(np.full((500, 3), 0.2), np.ones((500, 3)))
    assert result.status == "too_few_points", "500 copies of one point downsample to one voxel"


unit_quats = st.builds(lambda s: Rotation.random(random_state=s).as_quat(), seeds)


@settings(max_examples=100, deadline=None)
@given(unit_quats, unit_quats, st.floats(0.0, 1.0))
def test_slerp_hits_endpoints_and_keeps_unit_norm(q0, q1, t):
    same = lambda a, b: abs(abs(float(np.dot(a, b))) - 1.0) < 1e-9
    assert same(slerp(q0, q1, 0.0), q0) and same(slerp(q0, q1, 1.0), q1)
    mid = slerp(q0, q1, t)
    assert abs(np.linalg.norm(mid) - 1.0) < 1e-12
    r0, r1, rm = quat_to_matrix(q0), quat_to_matrix(q1), quat_to_matrix(mid)
    total = rotation_angle(r0.T @ r1)
    assert abs(rotation_angle(r0.T @ rm) - t * total) < 1e-6, "moves a fraction t along the shortest arc"
    torch_mid = torch_slerp(torch.tensor(q0), torch.tensor(q1), torch.tensor(t))
    assert same(torch_mid.numpy(), mid)


def test_slerp_is_safe_as_the_angle_goes_to_zero():
    q = np.array([0.1, 0.2, 0.3, 0.9])
    q /= np.linalg.norm(q)
    for eps in (0.0, 1e-12, 1e-8):
        q1 = q + eps
        q1 /= np.linalg.norm(q1)
        out = slerp(q, q1, 0.3)
        assert np.isfinite(out).all() and abs(abs(np.dot(out, q)) - 1) < 1e-9
    q_t = torch.tensor(q, requires_grad=True)
    torch_slerp(q_t, q_t.detach().clone(), torch.tensor(0.5)).sum().backward()
    assert torch.isfinite(q_t.grad).all()


@settings(max_examples=50, deadline=None)
@given(seeds)
def test_torch_quaternion_conversions_match_scipy(seed):
    r = Rotation.random(8, random_state=seed).as_matrix()
    q = torch_matrix_to_quat(torch.tensor(r)).numpy()
    assert np.allclose(q, matrix_to_quat(r), atol=1e-9)
    assert np.allclose(torch_quat_to_matrix(torch.tensor(q)).numpy(), r, atol=1e-9)


def test_quaternion_average_ignores_sign_and_finds_the_mean():
    base = Rotation.from_euler("xyz", [10, 20, 30], degrees=True)
    offsets = Rotation.from_rotvec(np.array([[0.05, 0, 0], [-0.05, 0, 0], [0, 0.05, 0], [0, -0.05, 0]]))
    quats = (base * offsets).as_quat()
    quats[1] *= -1
    mean = average_quaternions(quats)
    assert rotation_angle(base.as_matrix().T @ quat_to_matrix(mean)) < 1e-3


def test_smoothing_leaves_constant_velocity_unchanged_in_the_interior_and_has_no_lag():
    t = np.arange(40)[:, None] * np.array([[0.01, -0.02, 0.005]])
    smoothed = moving_average(t, 7)
    assert np.allclose(smoothed, t), "a centred window on a linear signal is exact, borders included"
    quats = Rotation.from_rotvec(np.outer(np.arange(40) * 0.02, [0, 0, 1])).as_quat()
    smooth_q = smooth_quaternions(quats, 7)
    angles = [rotation_angle(quat_to_matrix(a).T @ quat_to_matrix(b)) for a, b in zip(quats, smooth_q)]
    assert max(angles[3:-3]) < 1e-3 and max(angles) < 1e-3


def test_smoothing_reduces_noise():
    rng = np.random.default_rng(0)
    clean = np.cumsum(np.full((200, 3), 0.001), axis=0)
    noisy = clean + rng.normal(scale=0.002, size=clean.shape)
    assert np.abs(moving_average(noisy, 9) - clean).mean() < 0.5 * np.abs(noisy - clean).mean()


@settings(max_examples=60, deadline=None)
@given(seeds, st.floats(0.1, 10.0))
def test_umeyama_recovers_a_similarity(seed, scale):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(30, 3))
    rotation = random_rotation(seed)
    shift = rng.normal(size=3)
    s, r, t = umeyama(points, scale * points @ rotation.T + shift)
    assert abs(s - scale) < 1e-8 * scale and np.allclose(r, rotation, atol=1e-8) and np.allclose(t, shift, atol=1e-7)
    s1, _, _ = umeyama(points, points @ rotation.T + shift, with_scale=False)
    assert s1 == 1.0


def test_weighted_umeyama_ignores_what_has_no_weight():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(40, 3))
    rotation = random_rotation(3)
    target = 2.0 * points @ rotation.T + 0.5
    target[:10] = rng.normal(size=(10, 3))  # outliers
    weights = np.r_[np.zeros(10), np.ones(30)]
    s, r, t = umeyama(points, target, weights=weights)
    assert s == pytest.approx(2.0) and np.allclose(r, rotation, atol=1e-9) and np.allclose(t, 0.5)
    assert not np.allclose(umeyama(points, target)[1], rotation, atol=1e-3), "unweighted, the outliers count"


def test_continuous_quaternions_keep_one_sign_through_a_half_turn():
    from workers.geometry.rotations import continuous_quaternions, matrix_to_quat

    turn = Rotation.from_euler("z", np.linspace(0.0, 340.0, 35)[:, None], degrees=True).as_matrix()
    canonical = matrix_to_quat(turn)  # w >= 0: jumps where the turn passes 180 degrees
    assert (np.sum(canonical[1:] * canonical[:-1], axis=1) < 0).any()
    smooth = continuous_quaternions(canonical)
    assert (np.sum(smooth[1:] * smooth[:-1], axis=1) > 0).all()
    assert np.allclose(np.abs(np.sum(smooth * canonical, axis=1)), 1.0) and np.allclose(smooth[0], canonical[0])
