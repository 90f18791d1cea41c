"""RGB-D odometry on an exactly rendered scene: a textured table seen by a moving camera, with a mover on it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workers.geometry.odometry import depth_at, moving_region, rgbd_odometry

WIDTH, HEIGHT = 320, 240
INTRINSICS = (260.0, 260.0, 159.5, 119.5)


def texture(seed: int, contrast: float = 1.0) -> np.ndarray:
    """A 1 m x 1 m table texture (1 mm a texel): blobs of random grey at several sizes."""
    import cv2

    rng = np.random.default_rng(seed)
    layers = [cv2.resize(rng.uniform(size=(n, n)).astype(np.float32), (1000, 1000)) for n in (12, 40, 120)]
    grey = sum(layers) / len(layers)
    grey = (grey - grey.min()) / (grey.max() - grey.min())
    return (128 + contrast * 127 * (2 * grey - 1)).astype(np.uint8)


def render(table: np.ndarray, r_world_cam: np.ndarray, t_world_cam: np.ndarray, mover=None):
    """(image, depth, the mover's pixels) of the table z = 0 (world frame, the texture over x, y in [-0.5, 0.5]
    m) from the camera at (R, t); ``mover`` (centre, half size, texture offset): a textured square 5 cm above
    the table."""
    import cv2

    fx, fy, cx, cy = INTRINSICS
    xs, ys = np.meshgrid(np.arange(WIDTH), np.arange(HEIGHT))
    rays = np.stack([(xs - cx) / fx, (ys - cy) / fy, np.ones_like(xs, float)], -1) @ r_world_cam.T
    depth = np.zeros((HEIGHT, WIDTH))
    image = np.zeros((HEIGHT, WIDTH), np.uint8)
    on_mover = np.zeros((HEIGHT, WIDTH), bool)
    planes = [(0.0, None)] + ([(0.05, mover)] if mover is not None else [])
    for height, square in planes:
        scale = (height - t_world_cam[2]) / rays[..., 2]  # ray length to the plane, in units of z_cam
        hit = t_world_cam + scale[..., None] * rays
        inside = (scale > 0) & (np.abs(hit[..., 0]) < 0.5) & (np.abs(hit[..., 1]) < 0.5)
        u, v = hit[..., 0] + 0.5, hit[..., 1] + 0.5
        if square is not None:
            centre, half, offset = square
            inside &= (np.abs(hit[..., 0] - centre[0]) < half) & (np.abs(hit[..., 1] - centre[1]) < half)
            u, v = u - centre[0] + offset, v - centre[1] + offset  # the square carries its own texture along
        grey = cv2.remap(table, (u * 999).astype(np.float32), (v * 999).astype(np.float32), cv2.INTER_LINEAR)
        image = np.where(inside, grey, image)
        depth = np.where(inside, scale, depth)
        on_mover |= inside & (square is not None)
    return np.repeat(image[..., None], 3, axis=2), depth, on_mover


def camera_path(frames: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """A camera 45 cm above the table looking down at 50 degrees, sweeping sideways and turning."""
    poses = []
    for k in range(frames):
        s = k / (frames - 1)
        turn = Rotation.from_euler("xyz", [-130 + 6 * s, 0, 8 * s], degrees=True)
        poses.append((turn.as_matrix(), np.array([0.06 * s, -0.35 + 0.03 * s, 0.45 - 0.02 * s])))
    return poses


def relative(poses):
    r0, t0 = poses[0]
    return [(r0.T @ r, r0.T @ (t - t0)) for r, t in poses]


def test_a_moving_camera_over_a_textured_table_is_recovered_and_a_mover_on_it_is_not_followed():
    table = texture(0)
    poses = camera_path(16)
    movers = [((0.02 + 0.012 * k, 0.0), 0.06, 0.3) for k in range(len(poses))]  # slides 18 cm in 16 frames
    frames = [render(table, r, t, mover) for (r, t), mover in zip(poses, movers)]
    truth = relative(poses)
    for masked in (True, False):  # the mover left out as the object's mask would, or left to RANSAC
        moving = [moving_region(depth.shape, mover, None, 4) if masked else None for _, depth, mover in frames]
        motion = rgbd_odometry([f[0] for f in frames], [f[1] for f in frames], moving, INTRINSICS)
        assert motion.solved and motion.sigma_deg < 0.2, (masked, motion.sigma_deg)
        for (r_true, t_true), r, t in zip(truth, motion.rotations, motion.translations):
            assert np.degrees(Rotation.from_matrix(r_true.T @ r).magnitude()) < 0.3, masked
            assert np.linalg.norm(t - t_true) < 0.005, masked
    first = frames[0]
    still = rgbd_odometry([first[0]] * 5, [first[1]] * 5, [None] * 5, INTRINSICS)
    assert still.solved and np.allclose(still.translations, 0, atol=1e-6), "a still camera stays put"


def test_a_table_without_texture_leaves_the_camera_unknown_rather_than_guessed():
    poses = camera_path(8)
    frames = [render(texture(1, contrast=0.0), r, t) for r, t in poses]
    motion = rgbd_odometry([f[0] for f in frames], [f[1] for f in frames], [None] * len(frames), INTRINSICS)
    assert not motion.solved


def test_depth_between_pixels_is_interpolated_and_refused_across_an_occluding_edge():
    depth = np.array([[1.0, 1.08], [1.0, 1.08]])
    assert depth_at(depth, np.array([[0.25, 0.5]])) == pytest.approx([1.02])
    edge = np.array([[1.0, 2.0], [1.0, 2.0]])
    hole = np.array([[1.0, 0.0], [1.0, 1.0]])
    assert depth_at(edge, np.array([[0.5, 0.5]]))[0] == 0 and depth_at(hole, np.array([[0.5, 0.5]]))[0] == 0


def test_the_moving_region_grown_inside_its_box_is_the_whole_frame_dilation():
    """``moving_region`` dilates only the box its pixels can reach; that is what dilating the frame gives."""
    import cv2

    rng = np.random.default_rng(5)
    for _ in range(40):
        shape = (int(rng.integers(30, 120)), int(rng.integers(30, 160)))
        mover = np.zeros(shape, bool)
        if rng.random() < 0.5:
            y, x = int(rng.integers(0, shape[0])), int(rng.integers(0, shape[1]))
            mover[y : y + 8, x : x + 12] = True
        joints = None if rng.random() < 0.3 else rng.uniform(-10, max(shape) + 10, size=(21, 2))
        margin = float(rng.uniform(0.5, 25))
        region = mover.astype(np.uint8)
        if joints is not None:
            cv2.fillConvexPoly(region, cv2.convexHull(np.round(joints).astype(np.int32)), 1)
        radius = max(1, round(margin))
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        assert (moving_region(shape, mover, joints, margin) == (cv2.dilate(region, kernel) > 0)).all()
