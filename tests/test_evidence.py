"""The cue evidence the alpha head sees: each feature says what it claims, on clouds and hands built here."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workers.compose.blind_turns import filled_object_rotations
from workers.compose.evidence import FEATURES, frame_evidence, pair_evidence, rotation_observability
from workers.compose.inputs import VideoInputs
from workers.compose.object_cue import GreyFrames, ObjectCueParams, object_rotations

INTRINSICS = (300.0, 300.0, 160.0, 120.0)


def sphere(count: int, rng) -> np.ndarray:
    points = rng.normal(size=(count, 3))
    return 0.04 * points / np.linalg.norm(points, axis=1, keepdims=True)


def box(count: int, rng) -> np.ndarray:
    points = rng.uniform(-1, 1, (count, 3)) * [0.03, 0.045, 0.065]
    face = rng.integers(0, 3, count)
    points[np.arange(count), face] = np.sign(points[np.arange(count), face]) * np.array([0.03, 0.045, 0.065])[face]
    return points


def hand(centre: np.ndarray) -> np.ndarray:
    """21 joints spread around a wrist behind the object (fixed shape)."""
    offsets = np.random.default_rng(5).normal(scale=0.03, size=(21, 3))
    offsets[0] = 0.0
    return centre + np.array([0.0, 0.05, 0.0]) + offsets


def video(clouds: list[np.ndarray], wrists: list[np.ndarray], hand_seen=None) -> VideoInputs:
    count = len(clouds)
    hand_ok = np.ones(count, bool) if hand_seen is None else np.asarray(hand_seen)
    joints = np.stack([hand(w) for w in wrists])
    centroid = np.stack([c.mean(axis=0) for c in clouds])
    spread = np.array([np.sqrt(((c - c.mean(axis=0)) ** 2).sum(axis=1).mean()) for c in clouds])
    fx, fy, cx, cy = INTRINSICS
    joints_px = np.stack(
        [joints[..., 0] / joints[..., 2] * fx + cx, joints[..., 1] / joints[..., 2] * fy + cy], axis=-1
    )
    return VideoInputs(
        frame_index=np.arange(count),
        source_frame_index=np.arange(count),
        timestamp_s=np.arange(count) / 30.0,
        crops=np.zeros((count, 16, 16, 3), np.uint8),
        mask_crops=np.ones((count, 16, 16), np.float32),
        mask_area=np.full(count, 900),
        joints_px=np.where(hand_ok[:, None, None], joints_px, 0.0),
        joints_uv=np.zeros((count, 21, 2)),
        joints_cam=np.where(hand_ok[:, None, None], joints, 0.0),
        hand_ok=hand_ok,
        centroid=centroid,
        spread=spread,
        obj_ok=np.ones(count, bool),
        points=[c.astype(np.float32) for c in clouds],
        object_cloud=np.zeros((count, 8, 3), np.float32),
        intrinsics=INTRINSICS,
        width=320,
        height=240,
        grey=GreyFrames(lambda k: np.zeros((240, 320, 3), np.uint8), INTRINSICS),
        support_plane=np.full((count, 4), np.nan),
        camera_rotations=np.tile(np.eye(3), (count, 1, 1)),
        camera_translations=np.zeros((count, 3)),
    )


def features(inputs: VideoInputs, pairs):
    cues = object_rotations(inputs.points, pairs, ObjectCueParams(method="icp"))
    return dict(zip(FEATURES, pair_evidence(inputs, frame_evidence(inputs), pairs, cues).T))


def can(count: int, rng) -> np.ndarray:
    angle, height = rng.uniform(0, 2 * np.pi, count), rng.uniform(-0.06, 0.06, count)
    return np.stack([0.033 * np.cos(angle), 0.033 * np.sin(angle), height], axis=1)


def observability(cloud: np.ndarray, rng) -> float:
    seen = cloud[cloud[:, 1] < 0] * (
        1 + 0.01 * rng.normal(size=(int((cloud[:, 1] < 0).sum()), 1))
    )  # the half in view, noisy
    return rotation_observability(
        seen, seen.mean(axis=0), float(np.sqrt(((seen - seen.mean(axis=0)) ** 2).sum(axis=1).mean())), rng
    )


def test_icp_cannot_see_a_sphere_turn_or_a_can_spin_but_sees_a_box_turn():
    rng = np.random.default_rng(0)
    ball, tin, brick = (observability(shape(1500, rng), rng) for shape in (sphere, can, box))
    assert ball < 0.6 and tin < 0.6, (ball, tin)
    assert brick > 0.75 and brick > ball + 0.2 and brick > tin + 0.2, (brick, ball, tin)


def test_relative_motion_is_zero_when_the_object_moves_with_the_hand_and_large_when_it_stays():
    rng = np.random.default_rng(1)
    cloud = box(500, rng) + [0.0, 0.0, 0.5]
    shift = np.array([0.04, 0.0, 0.0])
    carried = video([cloud, cloud + shift], [cloud.mean(axis=0), cloud.mean(axis=0) + shift])
    approached = video([cloud, cloud], [cloud.mean(axis=0) + shift, cloud.mean(axis=0)])
    assert features(carried, [(0, 1)])["relative_motion"][0] < 0.05
    assert features(approached, [(0, 1)])["relative_motion"][0] > 0.2


def test_the_cue_angle_and_the_hand_flag_follow_the_cues():
    rng = np.random.default_rng(2)
    cloud = box(500, rng)
    turn = Rotation.from_euler("z", 20, degrees=True).as_matrix()
    centre = np.array([0.0, 0.0, 0.5])
    turned = video([cloud + centre, cloud @ turn.T + centre], [centre, centre], hand_seen=[True, True])
    row = features(turned, [(0, 1)])
    assert abs(np.degrees(row["object_angle"][0]) - 20.0) < 2.0, "ICP sees the box turn"
    assert np.degrees(row["cue_angle"][0]) > 15.0, "the hand did not turn: the cues disagree"
    unseen = video([cloud + centre, cloud @ turn.T + centre], [centre, centre], hand_seen=[True, False])
    row = features(unseen, [(0, 1)])
    assert row["hand_ok"][0] == 0 and row["cue_angle"][0] == 0 and row["relative_motion"][0] == 0, (
        "no hand, no hand evidence"
    )


def turned_pair(cloud: np.ndarray, object_turn: np.ndarray, hand_turn: np.ndarray, rng) -> VideoInputs:
    """Two frames of ``cloud`` (the half facing the camera, noisy) turned by ``object_turn`` about its centre,
    held by a hand turned by ``hand_turn`` about the same centre."""
    centre = np.array([0.0, 0.0, 0.5])
    frames = [cloud, cloud @ object_turn.T]
    seen = [c[c[:, 2] < 0.0] * (1 + 0.005 * rng.normal(size=(int((c[:, 2] < 0).sum()), 1))) + centre for c in frames]
    inputs = video(seen, [centre, centre])
    joints = inputs.joints_cam.copy()
    joints[1] = (joints[0] - centre) @ hand_turn.T + centre
    return replace(inputs, joints_cam=joints)


def filled(inputs: VideoInputs) -> tuple[np.ndarray, np.ndarray]:
    """(ICP's rotation, the filled object cue) for the pair (0, 1)."""
    cues = object_rotations(inputs.points, [(0, 1)], ObjectCueParams(method="icp"))
    rotations = filled_object_rotations(inputs, frame_evidence(inputs, turns=True), [(0, 1)], cues)
    return cues.rotations[0], rotations[0]


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(a.T @ b).magnitude()))


def test_the_hand_fills_the_spin_icp_cannot_see_and_icp_keeps_the_turn_it_sees():
    rng = np.random.default_rng(3)
    spin = Rotation.from_euler("y", 15, degrees=True).as_matrix()  # about the can's axis (its y, across the view)
    tin = can(3000, rng)[:, [0, 2, 1]]  # axis along y
    icp, cue = filled(turned_pair(tin, spin, spin, rng))
    assert angle_deg(icp, spin) > 10.0, "ICP does not see the can spin"
    assert angle_deg(cue, spin) < 3.0, "the hand's spin fills it"

    brick = box(3000, rng)
    turn = Rotation.from_euler("y", 15, degrees=True).as_matrix()
    wrong_hand = Rotation.from_euler("x", 25, degrees=True).as_matrix()
    icp, cue = filled(turned_pair(brick, turn, wrong_hand, rng))
    assert angle_deg(icp, turn) < 3.0, "ICP sees the box turn"
    assert angle_deg(cue, icp) < 0.15 * angle_deg(wrong_hand, icp), (
        "a turn ICP sees stays ICP's, whatever the hand says"
    )


def test_without_the_hand_or_with_the_fill_off_the_object_cue_is_icps():
    rng = np.random.default_rng(4)
    spin = Rotation.from_euler("y", 15, degrees=True).as_matrix()
    inputs = turned_pair(can(3000, rng)[:, [0, 2, 1]], spin, spin, rng)
    cues = object_rotations(inputs.points, [(0, 1)], ObjectCueParams(method="icp"))
    off = filled_object_rotations(inputs, frame_evidence(inputs, turns=True), [(0, 1)], cues, enabled=False)
    assert np.allclose(off, cues.rotations)
    no_hand = replace(inputs, hand_ok=np.array([True, False]))
    kept = filled_object_rotations(no_hand, frame_evidence(no_hand, turns=True), [(0, 1)], cues)
    assert np.allclose(kept, cues.rotations)
    with pytest.raises(ValueError, match="needs the per-frame turn information"):
        filled_object_rotations(inputs, frame_evidence(inputs), [(0, 1)], cues)
