"""The synthetic corpus: ground truth consistent with the render, determinism, and a full run."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from workers.datasets.gt_corpus import GroundTruth
from workers.formats import column_array, decode_depth, decode_labels
from workers.synth import SynthSpec, write_corpus
from workers.synth.motion import PHASES

from conftest import run_cli, write_config

SPEC = SynthSpec(videos=3, seed=5, frames=20, width=96, height=72)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth")
    write_corpus(str(out), SPEC)
    return out


def _video_ids(corpus: Path) -> list[str]:
    return sorted(p.name for p in (corpus / "gt").iterdir())


def _mesh_surface_points(path: Path, count: int = 3000) -> np.ndarray:
    """Points spread over the mesh's surface (area-weighted), read from its PLY file."""
    lines = path.read_text().splitlines()
    vertices_n = int(next(row for row in lines if row.startswith("element vertex")).split()[-1])
    start = lines.index("end_header") + 1
    vertices = np.array([[float(v) for v in row.split()] for row in lines[start : start + vertices_n]])
    faces = np.array([[int(v) for v in row.split()[1:]] for row in lines[start + vertices_n :] if row.strip()])
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    rng = np.random.default_rng(0)
    pick = rng.choice(len(faces), count, p=area / area.sum())
    u, v = rng.uniform(size=(2, count))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return a[pick] + u[:, None] * (b - a)[pick] + v[:, None] * (c - a)[pick]


def test_projected_ground_truth_lands_on_the_right_pixels(corpus):
    for video_id in _video_ids(corpus):
        gt = corpus / "gt" / video_id
        poses = GroundTruth(str(corpus / "gt" / video_id)).poses()
        manifest = {row.split(",")[1]: row.split(",") for row in (corpus / "manifest.csv").read_text().splitlines()[1:]}
        fx, fy, cx, cy = (float(v) for v in manifest[video_id][4:8])
        masks = [decode_labels(b) for b in pq.read_table(gt / "masks.parquet").column("mask_png").to_pylist()]
        depth_rows = pq.read_table(gt / "depth.parquet").to_pylist()
        hands = pq.read_table(gt / "hand_joints.parquet")
        joints_px = column_array(hands, "joints_px", (21, 2))
        joints_cam = column_array(hands, "joints_cam_m", (21, 3))
        vertices = _mesh_surface_points(gt / "object_mesh.ply")
        object_hits = hand_hits = total_object = total_hand = depth_checked = 0
        for t in range(SPEC.frames):
            labels = masks[t]
            depth = decode_depth(depth_rows[t]["depth_png"], depth_rows[t]["depth_scale_m"])
            rotation = Rotation.from_quat(poses.quat_xyzw[t]).as_matrix()
            points = vertices @ rotation.T + poses.t_xyz_m[t]
            u = np.round(fx * points[:, 0] / points[:, 2] + cx).astype(int)
            v = np.round(fy * points[:, 1] / points[:, 2] + cy).astype(int)
            inside = (u >= 0) & (u < SPEC.width) & (v >= 0) & (v < SPEC.height)
            u, v, z = u[inside], v[inside], points[inside, 2]
            front = np.abs(depth[v, u] - z) < 0.002
            object_hits += np.count_nonzero(labels[v[front], u[front]] == 1)
            total_object += np.count_nonzero(front)
            depth_checked += np.count_nonzero(labels[v, u] == 1)
            ju = np.round(joints_px[t, :, 0]).astype(int)
            jv = np.round(joints_px[t, :, 1]).astype(int)
            ok = (ju >= 0) & (ju < SPEC.width) & (jv >= 0) & (jv < SPEC.height)
            reprojected = np.stack(
                [
                    fx * joints_cam[t, :, 0] / joints_cam[t, :, 2] + cx,
                    fy * joints_cam[t, :, 1] / joints_cam[t, :, 2] + cy,
                ],
                1,
            )
            assert np.allclose(reprojected, joints_px[t])
            for k in np.nonzero(ok)[0]:
                window = (slice(max(0, jv[k] - 1), jv[k] + 2), slice(max(0, ju[k] - 1), ju[k] + 2))
                unoccluded = np.any(np.abs(depth[window] - joints_cam[t, k, 2]) < 0.012)
                if unoccluded:
                    total_hand += 1
                    hand_hits += np.any(labels[window] == 2)
        assert total_object > 200 and object_hits / total_object > 0.97, (video_id, object_hits, total_object)
        assert depth_checked > 0
        # Fingertips pressed on the object share its depth there, so a few land on object pixels.
        assert total_hand > 20 and hand_hits / total_hand > 0.93, (video_id, hand_hits, total_hand)


def test_ground_truth_tables_carry_labels(corpus):
    video_id = _video_ids(corpus)[0]
    pose = pq.read_table(corpus / "gt" / video_id / "object_pose.parquet")
    phases = set(pose.column("phase").to_pylist())
    assert phases <= {name for name, _ in PHASES} and "carry" in phases
    visible = pose.column("visible_fraction").to_numpy()
    assert np.all((visible >= 0) & (visible <= 1)) and visible.min() < visible.max()
    assert pose.column("contact").to_pylist()[0] is False, "the approach phase has no contact"


def test_same_seed_same_bytes_rendered_by_any_number_of_processes(corpus, tmp_path):
    again = tmp_path / "again"
    write_corpus(str(again), SPEC, workers=2)  # the fixture's corpus was rendered in this process
    digest = lambda root: {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }
    assert digest(again) == digest(corpus)


def test_rotation_speed_reaches_tens_of_degrees_per_second(tmp_path):
    fast = []
    for seed in range(4):
        spec = SynthSpec(videos=1, seed=seed, frames=48, width=32, height=24, fps=24.0)
        from workers.synth.motion import script

        motion = script(np.random.default_rng([seed, 0]), spec.frames, 0.05, False)
        rotations = Rotation.from_matrix(motion.world_obj[:, :3, :3])
        steps = (rotations[:-1].inv() * rotations[1:]).magnitude()
        fast.append(np.degrees(steps.max()) * spec.fps)
    assert max(fast) > 30.0


def test_pipeline_runs_on_the_synthetic_corpus_with_synthetic_backends(corpus, tmp_path):
    stages = {
        "decode": {},
        "mask": {"backend": {"name": "synthetic", "miss_probability": 0.0}},
        "pointmap": {"max_points": 500, "backend": {"name": "synthetic"}},
        "hands": {"backend": {"name": "synthetic"}},
    }
    config = write_config(tmp_path / "run.yaml", corpus / "manifest.csv", stages)
    result = run_cli("run", str(config), "--no-progress", check=True)
    assert "pointmap           3       0       0" in result.stdout
    store = tmp_path / "store"
    video_id = _video_ids(corpus)[0]
    masks = pq.read_table(next((store / "mask" / video_id).glob("*/masks.parquet")))
    assert masks.num_rows == SPEC.frames and max(masks.column("area_px").to_pylist()) > 0
    points = pq.read_table(next((store / "pointmap" / video_id).glob("*/points.parquet")))
    assert max(points.column("num_points").to_pylist()) <= 500
    centroid = column_array(points, "centroid_xyz_m", (3,))
    gt = GroundTruth(str(corpus / "gt" / video_id)).poses()
    ratio = np.nanmedian(centroid[:, 2] / gt.t_xyz_m[:, 2])
    assert 0.6 < ratio < 1.5, "centroid depth follows the object up to the per-video scale"
    hands = pq.read_table(next((store / "hands" / video_id).glob("*/hands.parquet")))
    joints = column_array(hands, "joints_cam_m", (21, 3))
    truth = column_array(pq.read_table(corpus / "gt" / video_id / "hand_joints.parquet"), "joints_cam_m", (21, 3))
    detected = hands.column("detected").to_numpy(zero_copy_only=False)
    error = np.linalg.norm(joints[detected] - truth[detected], axis=-1)
    assert 0.001 < np.median(error) < 0.03, "noisy, but near the truth"
    assert np.all(np.isnan(joints[~detected]))


def test_synthetic_backend_without_ground_truth_fails_clearly(tmp_path):
    from helpers.media import write_clip

    folder = tmp_path / "plain"
    folder.mkdir()
    write_clip(folder / "clip.mp4", frames=4)
    config = write_config(tmp_path / "run.yaml", folder, {"decode": {}, "hands": {"backend": {"name": "synthetic"}}})
    result = run_cli("run", str(config), "--no-progress")
    assert result.returncode == 1
    assert "[no_ground_truth]" in result.stdout and "'gt_uri' column" in result.stdout


def test_provided_and_rgbd_backends_reproduce_the_ground_truth(corpus, tmp_path):
    stages = {
        "decode": {},
        "mask": {"backend": {"name": "provided"}},
        "pointmap": {"backend": {"name": "rgbd"}},
        "hands": {"backend": {"name": "provided"}},
    }
    config = write_config(tmp_path / "run.yaml", corpus / "manifest.csv", stages)
    result = run_cli("run", str(config), "--no-progress", check=True)
    assert f"pointmap: {len(_video_ids(corpus))} camera tracked" in result.stdout, result.stdout
    store = tmp_path / "store"
    video_id = _video_ids(corpus)[0]
    from workers.formats import decode_mask

    masks = pq.read_table(next((store / "mask" / video_id).glob("*/masks.parquet"))).column("mask_png").to_pylist()
    truth = [
        decode_labels(b) == 1
        for b in pq.read_table(corpus / "gt" / video_id / "masks.parquet").column("mask_png").to_pylist()
    ]
    for blob, expected in zip(masks, truth):
        got = decode_mask(blob)
        assert (got is None and expected.sum() < 100) or np.array_equal(got, expected)
    for each in _video_ids(corpus):  # the camera's motion, from the still scene around the object
        estimated = pq.read_table(next((store / "pointmap" / each).glob("*/points.parquet")))
        assert all(estimated.column("cam_pose_valid").to_pylist()), each
        truth = GroundTruth(str(corpus / "gt" / each)).camera_poses_at(np.arange(SPEC.frames))
        assert truth is not None
        world_cam = Rotation.from_quat(truth[0])
        true_turn, true_shift = world_cam[0].inv() * world_cam, world_cam[0].inv().apply(truth[1] - truth[1][0])
        turn = Rotation.from_quat(column_array(estimated, "cam_quat_xyzw", (4,)))
        turn_error = np.degrees((true_turn.inv() * turn).magnitude()).max()
        shift_error = np.linalg.norm(column_array(estimated, "cam_t_xyz_m", (3,)) - true_shift, axis=1).max()
        assert turn_error < max(0.5, 0.35 * np.degrees(true_turn.magnitude()).max()), (each, turn_error)
        assert shift_error < max(0.005, 0.35 * np.linalg.norm(true_shift, axis=1).max()), (each, shift_error)
        plane = column_array(estimated, "support_plane", (4,))  # the table, z = 0 in the world, in camera axes
        true_normal = world_cam.inv().apply([0.0, 0.0, 1.0])
        true_offset = -truth[1][:, 2]
        seen = np.isfinite(plane).all(axis=1)
        assert seen.mean() > 0.9, each
        tilt = np.degrees(np.arccos(np.clip((plane[seen, :3] * true_normal[seen]).sum(axis=1), -1, 1)))
        assert tilt.max() < 2.0 and np.abs(plane[seen, 3] - true_offset[seen]).max() < 0.005, (each, tilt.max())
    points = pq.read_table(next((store / "pointmap" / video_id).glob("*/points.parquet")))
    gt = GroundTruth(str(corpus / "gt" / video_id)).poses()
    depth_z = column_array(points, "centroid_xyz_m", (3,))[:, 2]
    visible = ~np.isnan(depth_z)
    assert np.all(np.abs(depth_z[visible] - gt.t_xyz_m[visible, 2]) < 0.06), "metric: no unknown scale"
    hands = pq.read_table(next((store / "hands" / video_id).glob("*/hands.parquet")))
    joints = column_array(hands, "joints_cam_m", (21, 3))
    expected = column_array(pq.read_table(corpus / "gt" / video_id / "hand_joints.parquet"), "joints_cam_m", (21, 3))
    assert np.allclose(joints, expected)
    still = {**stages, "pointmap": {"backend": {"name": "rgbd", "camera_motion": False}}}  # another store
    config = write_config(tmp_path / "still.yaml", corpus / "manifest.csv", still, store=tmp_path / "still_store")
    result = run_cli("run", str(config), check=True)
    assert f"pointmap: {len(_video_ids(corpus))} camera taken as still" in result.stdout, result.stdout


def test_rgbd_without_depth_says_what_to_do(corpus, tmp_path):
    from conftest import write_manifest

    video_id = _video_ids(corpus)[0]
    manifest = write_manifest(
        tmp_path / "no_depth.csv",
        [{"uri": str(corpus / "videos" / f"{video_id}.mp4"), "gt_uri": str(corpus / "gt" / video_id)}],
    )
    stages = {
        "decode": {},
        "hands": {"backend": {"name": "provided"}},
        "mask": {"backend": {"name": "provided"}},
        "pointmap": {"backend": {"name": "rgbd"}},
    }
    result = run_cli("run", str(write_config(tmp_path / "run.yaml", manifest, stages)), "--no-progress")
    assert result.returncode == 1
    assert f"FAILED pointmap {video_id} [no_depth]" in result.stdout and "'depth_uri' column" in result.stdout
    bad = write_config(tmp_path / "bad.yaml", manifest, {"decode": {}, "mask": {"backend": {"name": "sam9"}}})
    rejected = run_cli("run", str(bad))
    assert rejected.returncode == 2 and "stages.mask.backend" in rejected.stderr


def _turn_deg(a: np.ndarray, b: np.ndarray) -> float:
    from workers.geometry.rotations import rotation_angle

    return float(np.degrees(rotation_angle(b[:3, :3] @ a[:3, :3].T)))


def test_the_diverse_motions_move_the_object_and_the_hand_differently():
    """Tipping, rolling, pushing and turning in the hand: the object turns far more than the hand does."""
    from workers.synth.motions import family_motion
    from workers.synth.objects import bottom_offset, random_shape, shape_mesh

    rng = np.random.default_rng(0)
    for family in ("tip", "roll", "push", "turn_in_hand"):
        for _ in range(3):
            shape = random_shape(rng, ("can",) if family == "roll" else ("box", "mug"))
            vertices, _ = shape_mesh(shape)
            motion = family_motion(
                family, rng, 40, vertices, bottom_offset(shape), float(shape.parts[0].size[0]), True, False
            )
            object_turn = _turn_deg(motion.world_obj[0], motion.world_obj[-1])
            hand_turn = _turn_deg(motion.world_hand[0], motion.world_hand[-1])
            assert object_turn > 14.0 and hand_turn < 0.55 * object_turn, (family, object_turn, hand_turn)
            assert motion.contact.any() and not motion.contact.all(), family
            assert (motion.world_obj[:, 2, 3] > 0.0).all(), f"{family}: the object stays above the table"


def test_a_diverse_corpus_mixes_motions_hands_and_objects_and_keeps_classic_seeds(tmp_path):
    spec = SynthSpec(videos=6, seed=3, frames=10, width=64, height=48, variety="diverse")
    write_corpus(str(tmp_path / "a"), spec)
    write_corpus(str(tmp_path / "b"), spec)
    digests = [
        {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
        for root in (tmp_path / "a", tmp_path / "b")
    ]
    assert digests[0] == digests[1], "the same diverse spec gives the same bytes"
    motions, hands = set(), set()
    for video_id in _video_ids(tmp_path / "a"):
        gt = tmp_path / "a" / "gt" / video_id
        motions.add(pq.read_table(gt / "object_pose.parquet").column("motion")[0].as_py())
        hands.add(pq.read_table(gt / "hand_joints.parquet").column("handedness")[0].as_py())
    assert len(motions) >= 3 and hands == {"left", "right"}, (motions, hands)
    assert json.loads((tmp_path / "a" / "dataset.json").read_text())["name"] == "synthetic-diverse"
    columns = pq.read_table(next((tmp_path / "a" / "gt").iterdir()) / "object_pose.parquet").column_names
    assert "motion" in columns, "diverse clips record their motion family (classic ones do not: their bytes are kept)"


def test_compose_synth_writes_the_variety_it_is_asked_for(tmp_path):
    """The command line passes --variety through (it once rendered classic clips whatever it was given)."""
    out = tmp_path / "cli"
    args = ("--videos", "2", "--seed", "3", "--frames", "4", "--size", "64x48")
    run_cli("synth", "--out", str(out), *args, "--variety", "diverse", check=True)
    assert json.loads((out / "dataset.json").read_text())["name"] == "synthetic-diverse"
    wrong = run_cli("synth", "--out", str(tmp_path / "x"), *args, "--variety", "wild")
    assert wrong.returncode == 2 and "--variety must be one of classic, diverse" in wrong.stderr
