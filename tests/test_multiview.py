"""Chunked multi-view geometry: overlapping chunks in arbitrary Sim(3) frames join into frame 0's camera."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from workers.backends.pointmap.multiview import chunk_ranges, from_extrinsics, from_pi3, join_chunks

from conftest import run_cli, write_config

FRAMES, SIDE = 23, 6


def test_chunk_ranges_overlap_and_cover_every_frame():
    assert chunk_ranges(10, 60, 10) == [(0, 10)]
    assert chunk_ranges(23, 8, 3) == [(0, 8), (5, 13), (10, 18), (15, 23)]
    with pytest.raises(ValueError, match="overlap"):
        chunk_ranges(23, 4, 4)


def scene(seed: int = 0):
    """Per frame, a camera-to-world pose and the world points its pixels see (a static wavy surface)."""
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (FRAMES, 1, 1))
    for k in range(FRAMES):
        poses[k, :3, :3] = Rotation.from_rotvec([0.02 * k, 0.03 * np.sin(k / 4), 0.01 * k]).as_matrix()
        poses[k, :3, 3] = [0.03 * k, 0.01 * np.cos(k / 3), 0.005 * k]
    u, v = np.meshgrid(np.linspace(-0.3, 0.3, SIDE), np.linspace(-0.2, 0.2, SIDE))
    local = np.stack([u, v, 1.0 + 0.1 * np.sin(3 * u) + rng.uniform(0, 0.05, u.shape)], axis=-1)
    points = np.einsum("fij,hwj->fhwi", poses[:, :3, :3], local) + poses[:, None, None, :3, 3]
    return poses, points


def random_sim3(rng):
    return float(np.exp(rng.uniform(-0.7, 0.7))), Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)


def in_first_camera(poses, points):
    inv = np.linalg.inv(poses[0])
    return np.einsum("ij,fj...->fi...", inv[:3, :3], np.moveaxis(points, -1, 1)).transpose(0, 2, 3, 1) + inv[
        :3, 3
    ], inv @ poses


def check_joined(joined, poses, points):
    expected_points, expected_poses = in_first_camera(poses, points)
    scale = np.linalg.norm(joined.cam_to_world[-1, :3, 3]) / np.linalg.norm(expected_poses[-1, :3, 3])
    assert np.abs(joined.points - scale * expected_points).max() < 1e-4 * max(1.0, scale)
    assert np.allclose(joined.cam_to_world[:, :3, :3], expected_poses[:, :3, :3], atol=1e-5)
    assert np.allclose(joined.cam_to_world[:, :3, 3], scale * expected_poses[:, :3, 3], atol=1e-5)


def test_pi3_and_flow3r_format_chunks_join_exactly():
    rng = np.random.default_rng(1)
    poses, points = scene()
    ranges = chunk_ranges(FRAMES, 8, 3)
    chunks = []
    for start, end in ranges:
        s, r, t = random_sim3(rng)
        world_points = s * points[start:end] @ r.T + t
        cam_to_world = poses[start:end].copy()
        cam_to_world[:, :3, :3] = r @ cam_to_world[:, :3, :3]
        cam_to_world[:, :3, 3] = s * cam_to_world[:, :3, 3] @ r.T + t
        outputs = {
            "points": torch.from_numpy(world_points[None]).float(),
            "conf": torch.full((1, end - start, SIDE, SIDE, 1), 3.0),
            "camera_poses": torch.from_numpy(cam_to_world[None]).float(),
        }
        chunks.append(from_pi3(outputs))
    check_joined(join_chunks(ranges, chunks), poses, points)


def test_vggt_format_chunks_join_and_noisy_pixels_are_outvoted_by_confidence():
    rng = np.random.default_rng(2)
    poses, points = scene(seed=3)
    ranges = chunk_ranges(FRAMES, 10, 4)
    chunks = []
    for start, end in ranges:
        s, r, t = random_sim3(rng)
        world_points = s * points[start:end] @ r.T + t
        confidence = np.full(world_points.shape[:3], 5.0)
        bad = rng.uniform(size=confidence.shape) < 0.1
        world_points[bad] += rng.normal(scale=0.5, size=(bad.sum(), 3))
        confidence[bad] = 1.0
        extrinsic = np.zeros((end - start, 3, 4))
        for k, pose in enumerate(poses[start:end]):
            rotation = r @ pose[:3, :3]
            position = s * r @ pose[:3, 3] + t
            extrinsic[k, :, :3] = rotation.T
            extrinsic[k, :, 3] = -rotation.T @ position
        chunks.append(from_extrinsics(world_points, confidence, extrinsic))
    joined = join_chunks(ranges, chunks, keep_fraction=0.5)
    clean = joined.confidence > 2.0
    expected_points, expected_poses = in_first_camera(poses, points)
    scale = np.linalg.norm(joined.cam_to_world[-1, :3, 3]) / np.linalg.norm(expected_poses[-1, :3, 3])
    assert np.abs(joined.points[clean] - scale * expected_points[clean]).max() < 1e-4
    assert np.allclose(joined.cam_to_world[:, :3, :3], expected_poses[:, :3, :3], atol=1e-5)


def test_missing_model_package_fails_with_the_install_hint(synth_corpus, tmp_path):
    stages = {
        "decode": {},
        "hands": {"backend": {"name": "synthetic"}},
        "mask": {"backend": {"name": "synthetic"}},
        "pointmap": {"backend": {"name": "vggt", "checkpoint": "facebook/VGGT-1B"}},
    }
    config = write_config(tmp_path / "run.yaml", synth_corpus / "manifest.csv", stages)
    assert run_cli("run", str(config)).returncode == 1
    status = run_cli("status", str(config)).stdout
    assert "missing_package" in status and "github.com/facebookresearch/vggt" in status
