"""The rolling cue: the support plane from depth, and the turn of a ball or a lying can rolled along it."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from workers.compose.evidence import smooth_turn_information
from workers.geometry.rolling import (
    RollingParams,
    Rolls,
    frames_needing_information,
    rolling_turns,
    with_rolled_turns,
)
from workers.geometry.support_plane import points_of, support_plane

from conftest import PERCEPTION_STAGES, run_cli, write_config

INTRINSICS = (300.0, 300.0, 160.0, 120.0)
TABLE = np.array([0.0, -np.sqrt(0.5), -np.sqrt(0.5), -0.45])  # n . x = d, n facing the camera: a tilted table
UP = TABLE[:3]
RADIUS = 0.035


def table_depth(height=240, width=320) -> np.ndarray:
    """The depth of the tilted table plane seen by the camera (every pixel's ray meets it)."""
    fx, fy, cx, cy = INTRINSICS
    xs, ys = np.meshgrid((np.arange(width) - cx) / fx, (np.arange(height) - cy) / fy)
    rays = np.stack([xs, ys, np.ones_like(xs)], axis=-1)
    return TABLE[3] / (rays @ UP)


def visible_sphere(centre: np.ndarray, rng, count=600) -> np.ndarray:
    """Points of the half of a sphere facing the camera, with 1 mm noise."""
    directions = rng.normal(size=(4 * count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = centre + RADIUS * directions
    facing = (directions * -points).sum(axis=1) > 0
    return points[facing][:count] + rng.normal(0, 0.001, (min(count, int(facing.sum())), 3))


def visible_box(centre: np.ndarray, rng, count=600) -> np.ndarray:
    """Points of the faces of a box (resting on the table, turned 30 degrees on it) that face the camera."""
    half = np.array([0.06, 0.035, 0.04])
    points = rng.uniform(-1, 1, (8 * count, 3)) * half
    face = rng.integers(0, 3, len(points))
    sign = np.sign(points[np.arange(len(points)), face])
    points[np.arange(len(points)), face] = sign * half[face]
    normals = np.zeros_like(points)
    normals[np.arange(len(points)), face] = sign
    frame = Rotation.align_vectors([UP], [[0.0, 0.0, 1.0]])[0] * Rotation.from_euler("z", 30, degrees=True)
    points, normals = centre + frame.apply(points), frame.apply(normals)
    return points[(normals * -points).sum(axis=1) > 0][:count] + rng.normal(0, 0.001, (count, 3))


def visible_lying_can(centre: np.ndarray, rng, count=600, length=0.10) -> np.ndarray:
    """Points of the side of a can lying on the table (its axis along the table's y direction, across the
    travel) that face the camera, with 1 mm noise."""
    along = np.array([0.0, 1.0, 0.0]) - (np.array([0.0, 1.0, 0.0]) @ UP) * UP
    along /= np.linalg.norm(along)
    third = np.cross(UP, along)
    angle = rng.uniform(0, 2 * np.pi, 4 * count)
    radial = np.outer(np.cos(angle), UP) + np.outer(np.sin(angle), third)
    points = centre + RADIUS * radial + np.outer(rng.uniform(-length / 2, length / 2, 4 * count), along)
    facing = (radial * -points).sum(axis=1) > 0
    points = points[facing][:count]
    return points + rng.normal(0, 0.001, points.shape)


def leaked(cloud: np.ndarray, rng, table=60, above=30) -> np.ndarray:
    """The cloud with what a mask's boundary lets in: table points around the object's foot and a patch of
    something (a fingertip) a can's width above its top."""
    foot = cloud.mean(axis=0) - RADIUS * UP
    spread = rng.normal(0, 0.02, (table, 3))
    table_points = foot + spread - (spread @ UP)[:, None] * UP
    finger = cloud.mean(axis=0) + 3.2 * RADIUS * UP + rng.normal(0, 0.005, (above, 3))
    return np.concatenate([cloud, table_points, finger])


def on_table(along: float) -> np.ndarray:
    """A point resting ``RADIUS`` above the table, ``along`` metres along the table's x axis."""
    base = np.array([0.0, 0.0, 0.6])
    base = base - (base @ UP - TABLE[3]) * UP  # onto the table
    return base + np.array([along, 0.0, 0.0]) + RADIUS * UP


def information(clouds: list[np.ndarray]) -> np.ndarray:
    rng = np.random.default_rng(0)
    out = []
    for cloud in clouds:
        centre = cloud.mean(axis=0)
        spread = float(np.sqrt(((cloud - centre) ** 2).sum(axis=1).mean()))
        values, axes = smooth_turn_information(cloud, centre, spread, rng)
        out.append(axes @ np.diag(values) @ axes.T)
    return np.stack(out)


def rolls_for(clouds, planes=None, cameras=None, params=RollingParams()) -> Rolls:
    count = len(clouds)
    rotations, translations = (
        cameras if cameras is not None else (np.tile(np.eye(3), (count, 1, 1)), np.zeros((count, 3)))
    )
    return rolling_turns(
        clouds,
        np.stack([c.mean(axis=0) for c in clouds]),
        np.tile(TABLE, (count, 1)) if planes is None else planes,
        information(clouds),
        rotations,
        translations,
        [(k, k + 1) for k in range(count - 1)],
        params,
    )


def test_the_support_plane_is_found_under_an_object_and_faces_the_camera():
    depth = table_depth()
    object_pixels = np.zeros(depth.shape, bool)
    object_pixels[100:140, 140:180] = True
    depth[object_pixels] *= 0.9  # something standing on the table, left out of the fit
    plane = support_plane(depth, INTRINSICS, object_pixels, np.random.default_rng(0))
    assert np.allclose(plane, TABLE, atol=1e-3)
    points = points_of(depth.astype(np.float32), INTRINSICS)[:, object_pixels].T
    assert (points @ plane[:3] - plane[3] > 0).all(), "what stands on the table is above it"
    flipped = support_plane(depth, INTRINSICS, None, np.random.default_rng(1))
    assert flipped[3] < 0 and np.allclose(flipped, TABLE, atol=1e-3), "whatever the fit's own sign"
    assert np.isnan(support_plane(np.zeros_like(depth), INTRINSICS, None, np.random.default_rng(0))).all()


def test_a_ball_rolled_along_the_table_turns_by_its_travel_over_its_radius_about_the_axis_across_it():
    rng = np.random.default_rng(3)
    step = 0.004
    true_turn = Rotation.from_rotvec(step / RADIUS * np.cross(UP, [1.0, 0.0, 0.0])).as_matrix()
    clouds = [visible_sphere(on_table(k * step), rng) for k in range(14)]
    rolls = rolls_for(clouds)
    assert rolls.rolling[2:-2].all(), "away from the ends of the smoothing window every pair rolls"
    for k in np.flatnonzero(rolls.rolling)[2:-2]:
        error = Rotation.from_matrix(rolls.rotations[k] @ true_turn.T).magnitude()
        assert np.degrees(error) < 0.3 * np.degrees(step / RADIUS), f"pair {k}: {np.degrees(error):.2f} deg off"
    # the object cue saw nothing of the roll but a spin about the table's normal: that spin is kept
    spin = Rotation.from_rotvec(np.radians(2.0) * UP).as_matrix()
    filled = with_rolled_turns(np.tile(spin, (len(rolls.rolling), 1, 1)), rolls)
    k = int(np.flatnonzero(rolls.rolling)[3])
    turn = Rotation.from_matrix(filled[k]).as_rotvec()
    assert np.isclose(turn @ UP, np.radians(2.0), atol=np.radians(0.3)), "the turn about the other axes stays"
    assert np.isclose(turn @ rolls.axes[k], step / RADIUS, rtol=0.3), "the roll is the rolling cue's"
    assert np.array_equal(with_rolled_turns(np.tile(spin, (13, 1, 1)), Rolls.none(13)), np.tile(spin, (13, 1, 1)))


def test_the_roll_is_measured_in_the_world_when_the_camera_moves():
    rng = np.random.default_rng(4)
    step = 0.004
    world_turn = Rotation.from_rotvec(step / RADIUS * np.cross(UP, [1.0, 0.0, 0.0])).as_matrix()
    count = 12
    # T_cam0_cam: the camera turns 1 degree a frame about its y axis and slides sideways
    cam_r = Rotation.from_rotvec(np.outer(np.radians(np.arange(count)), [0.0, 1.0, 0.0])).as_matrix()
    cam_t = np.outer(np.arange(count), [0.002, 0.0, 0.0])
    clouds, planes = [], []
    for k in range(count):
        world = visible_sphere(on_table(k * step), rng)
        clouds.append((world - cam_t[k]) @ cam_r[k])  # into camera k's frame
        normal = cam_r[k].T @ UP
        planes.append([*normal, TABLE[3] - UP @ cam_t[k]])
    rolls = rolls_for(clouds, np.array(planes), (cam_r, cam_t))
    assert rolls.rolling[2:-2].all()
    for k in range(2, count - 3):
        truth = cam_r[k + 1].T @ cam_r[k] @ (cam_r[k].T @ world_turn @ cam_r[k])  # camera-frame rotation k -> k+1
        assert np.degrees(Rotation.from_matrix(rolls.rotations[k] @ truth.T).magnitude()) < 0.3 * np.degrees(
            step / RADIUS
        )


def test_no_roll_for_a_box_pushed_along_the_table_a_ball_carried_above_it_or_without_a_plane():
    rng = np.random.default_rng(5)
    boxes = [visible_box(on_table(k * 0.004) + (0.04 - RADIUS) * UP, rng) for k in range(10)]
    assert not rolls_for(boxes).rolling.any(), "a box shows its turn about every axis: it slides, it is not rolled"
    carried = [visible_sphere(on_table(k * 0.004) + 0.15 * UP, rng) for k in range(10)]
    assert not rolls_for(carried).rolling.any(), "a ball held above the table does not roll on it"
    lifted_then_put_down = carried[:5] + [visible_sphere(on_table(0.02), rng) for _ in range(5)]
    needed = frames_needing_information(lifted_then_put_down, np.tile(TABLE, (10, 1)))
    assert needed.tolist() == [False] * 2 + [True] * 8, "the turn information is read near resting frames only"
    balls = [visible_sphere(on_table(k * 0.004), rng) for k in range(10)]
    assert not rolls_for(balls, np.full((10, 4), np.nan)).rolling.any(), "no support plane seen: no rolling cue"
    assert not rolls_for(balls, params=RollingParams(enabled=False)).rolling.any()
    lifted = [visible_sphere(on_table(0.0) + k * 0.004 * UP, rng) for k in range(10)]
    assert not rolls_for(lifted).rolling[2:-2].any(), "moving off the plane, not along it"


@pytest.mark.slow
def test_a_rendered_ball_rolled_by_the_hand_is_tracked_through_compose_anchor_and_eval(tmp_path):
    """A plain ball pushed along the table: neither cue sees it turn (flow finds no texture, ICP no shape);
    its travel does. Without the rolling cue every row of the eval is some 70 degrees off."""
    from workers.synth import SynthSpec, write_corpus

    write_corpus(
        str(tmp_path / "corpus"), SynthSpec(videos=1, seed=2, frames=36, width=160, height=120, variety="diverse")
    )
    truth = pq.read_table(tmp_path / "corpus" / "gt" / "synth_002_000" / "object_pose.parquet")
    assert truth.column("motion")[0].as_py() == "roll" and "ball" in truth.column("shape")[0].as_py()
    rolling_phase = np.array(truth.column("phase").to_pylist()[:-1]) == "roll"
    errors = {}
    for rolling in (True, False):
        stages = {**PERCEPTION_STAGES, "compose": {"rolling": {"enabled": rolling}}, "anchor": {}}
        store = tmp_path / f"store_{rolling}"
        config = write_config(tmp_path / f"run_{rolling}.yaml", tmp_path / "corpus" / "manifest.csv", stages, store)
        run_cli("run", str(config), "--no-progress", check=True)
        assert json.loads(next((store / "compose").rglob("compose.json")).read_text())["rolling"]["enabled"] is rolling
        pairs = pq.read_table(next((store / "compose").rglob("pairs.parquet")))
        rolled = pairs.column("rolling").to_numpy(zero_copy_only=False)
        assert rolled[rolling_phase].mean() > (0.8 if rolling else -1) and (rolling or not rolled.any())
        out = tmp_path / f"eval_{rolling}.json"
        run_cli("eval", "--pred", str(config), "--gt", str(tmp_path / "corpus"), "--out", str(out), check=True)
        rows = json.loads(out.read_text())["datasets"]["synthetic-diverse"]
        errors[rolling] = {variant: rows[variant]["are_deg"] for variant in ("learned_alpha", "full")}
    assert errors[False]["learned_alpha"] > 40.0, errors
    assert errors[True]["learned_alpha"] < 0.25 * errors[False]["learned_alpha"], errors
    assert errors[True]["full"] < 0.25 * errors[False]["full"], (
        "the anchor keeps the roll: its direct estimates roll too"
    )


def test_a_lying_can_rolls_though_its_mask_lets_in_the_table_and_a_fingertip():
    """The shape test reads the object's own surface: the points on the table and those far above the
    object's top (the mask's leaks) would show a turn about the can's axis that its side does not."""
    from dataclasses import replace

    from test_evidence import video

    from workers.compose.inference import rolls_of

    rng = np.random.default_rng(7)
    step = 0.003
    clouds = [leaked(visible_lying_can(on_table(k * step), rng), rng) for k in range(12)]
    inputs = replace(video(clouds, [c.mean(axis=0) for c in clouds]), support_plane=np.tile(TABLE, (12, 1)))
    pairs = [(k, k + 1) for k in range(11)]
    untrimmed = RollingParams(floor_m=0.0, ceiling_ratio=0.0)
    assert not rolls_of(inputs, pairs, untrimmed).rolling[2:-2].any(), "the leaks show a turn about the axis"
    rolls = rolls_of(inputs, pairs, RollingParams())
    assert rolls.rolling[2:-2].all()
    truth = Rotation.from_rotvec(step / RADIUS * np.cross(UP, [1.0, 0.0, 0.0])).as_matrix()
    for k in range(2, 9):
        error = np.degrees(Rotation.from_matrix(rolls.rotations[k] @ truth.T).magnitude())
        assert error < 0.3 * np.degrees(step / RADIUS), f"pair {k}: {error:.2f} deg off"
