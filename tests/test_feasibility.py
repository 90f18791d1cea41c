"""Robot feasibility: a slow line passes both checks, leaving the workspace and flipping fail for the right reasons."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workers.robot.feasibility import FeasibilityParams, assess
from workers.robot.retarget import camera_rotation, eef_targets, grasp_candidates, place_camera

FPS = 24.0
FRAMES = 36


@pytest.fixture(scope="module")
def scene():
    from workers.robot.panda import PandaKinematics, make_env

    envs = {}

    def env_for(fps):
        if fps not in envs:
            envs[round(fps, 3)] = make_env(control_freq=round(fps, 3))
        return envs[round(fps, 3)]

    kin = PandaKinematics.from_env(env_for(FPS))
    yield kin, env_for
    for env in envs.values():
        env.close()


def line(length_m: float, frames: int = FRAMES):
    t = np.zeros((frames, 3)) + [0.0, 0.0, 0.6]
    t[:, 0] += np.linspace(0.0, length_m, frames)
    return np.tile(np.eye(3), (frames, 1, 1)), t


def run(scene, rotations, translations, **params):
    kin, env_for = scene
    frames = np.arange(len(translations))
    return assess(kin, env_for, frames, frames / FPS, rotations, translations, FeasibilityParams(**params))


def test_placement_puts_the_start_at_the_chosen_point_and_scales_long_paths():
    _, t = line(2.0)
    placement = place_camera(t, np.array([0.45, 0.0, 0.15]), 30.0, 0.35)
    assert placement.scale == pytest.approx(0.35 / 2.0)
    assert np.allclose(placement.rotation @ (placement.scale * t[0]) + placement.translation, [0.45, 0.0, 0.15])
    r = camera_rotation(30.0)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0) and r[2, 2] < 0  # looks down
    r_base_obj = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    for candidate in grasp_candidates(r_base_obj, 8, (-30.0, 0.0, 30.0)):
        _, rotations = eef_targets(r_base_obj[None], np.zeros((1, 3)), candidate, np.zeros(3))
        assert rotations[0][2, 2] < -0.8  # gripper z points down at the first frame


def test_slow_line_in_front_of_the_robot_passes_both_checks(scene):
    table, report = run(scene, *line(0.12))
    assert report.passed, report.reasons
    assert table.column("reachable").to_numpy(zero_copy_only=False).all()
    assert report.summary.max_position_residual_m < 1e-3
    assert report.summary.max_tracking_position_error_m < 0.03
    assert report.scale == 1.0 and len(report.grasp_search) == 24


def test_leaving_the_workspace_fails_as_unreachable_with_the_frame_range(scene):
    table, report = run(scene, *line(1.2), scale=1.0, dynamic=False)
    assert not report.passed
    reachable = table.column("reachable").to_numpy(zero_copy_only=False)
    first_bad = int(np.flatnonzero(~reachable)[0])
    assert 0 < first_bad < FRAMES - 1 and not reachable[first_bad:].any()
    assert f"unreachable at frames {first_bad}-{FRAMES - 1}" in report.reasons


def test_a_path_that_fails_the_kinematic_check_is_replayed_once_and_not_slowed_down_again(scene):
    """Slower retimings are for a path the OSC cannot track in time; one the Panda cannot reach fails whatever
    its timing, so its replay (kept for the report) runs once, at the retimed pace."""
    table, report = run(scene, *line(1.2), scale=1.0)
    assert not report.passed and any(r.startswith("unreachable") for r in report.reasons)
    assert any(r.startswith("OSC tracking error over tolerance") for r in report.reasons), report.reasons
    assert not any("slower retimings" in r for r in report.reasons), report.reasons
    once, _ = run(scene, *line(1.2), scale=1.0, tracking_retries=0)
    assert np.array_equal(table.column("timestamp_s").to_numpy(), once.column("timestamp_s").to_numpy())


def fast_turn(frames: int = FRAMES):
    """A slow line with a 90-degree turn about the vertical in 4 frames (about 20 rad/s at 24 fps)."""
    _, translations = line(0.05, frames)
    angles = np.clip((np.arange(frames) - frames // 2 + 1) / 4, 0.0, 1.0) * 90.0
    return Rotation.from_euler("z", angles[:, None], degrees=True).as_matrix(), translations


def test_a_fast_turn_fails_on_joint_velocity_at_the_video_pace(scene):
    _, report = run(scene, *fast_turn(), dynamic=False, retime=False)
    assert not report.passed
    velocity = [r for r in report.reasons if " velocity " in r]
    assert velocity and all(r.startswith("joint ") for r in velocity), report.reasons


def test_retiming_slows_the_turn_down_to_what_the_robot_can_track_and_keeps_the_pace_elsewhere(scene):
    table, report = run(scene, *fast_turn())
    assert report.passed, report.reasons
    assert report.retimed and report.summary.max_velocity_ratio <= 1.0 and report.summary.max_acceleration_ratio <= 1.0
    assert report.summary.max_tracking_position_error_m < 0.03
    times = table.column("timestamp_s").to_numpy()
    steps = np.diff(times)
    assert steps[FRAMES // 2 - 1 : FRAMES // 2 + 3].sum() > 1.0  # the quarter turn takes the robot over a second
    assert np.allclose(steps[3 : FRAMES // 2 - 8], 1 / FPS, rtol=1e-3)  # the slow line before it keeps the pace
    assert report.summary.duration_s == pytest.approx(times[-1])
    assert report.summary.demonstration_s == pytest.approx((FRAMES - 1) / FPS)


def test_time_scale_is_the_fastest_pace(scene):
    table, report = run(scene, *line(0.12), time_scale=2.0, dynamic=False)
    assert report.passed and not report.retimed
    steps = np.diff(table.column("timestamp_s").to_numpy())
    assert steps.min() >= 2 / FPS - 1e-9 and np.median(steps) == pytest.approx(2 / FPS)


def test_robosuite_prints_nothing_to_the_console():
    import subprocess
    import sys

    code = "from workers.robot.panda import make_env; make_env(20.0).close()"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert "robosuite" not in result.stdout + result.stderr, result.stdout + result.stderr


def test_the_robot_scene_is_the_same_whatever_numpy_did_before():
    """robosuite draws the cube's size and place from numpy's global generator: seeded, so feasibility and the
    robot view do not depend on the process's history (they once differed from run to run)."""
    from workers.robot.panda import make_env, seeded_scene

    scenes = []
    for history in (1, 2):
        np.random.seed(history)
        env = make_env(20.0)
        with seeded_scene():
            env.reset()
        model, data = env.sim.model._model, env.sim.data._data
        scenes.append((model.geom("cube_g0").size.copy(), data.xpos[model.body("cube_main").id].copy()))
        after = np.random.random()
        np.random.seed(history)
        assert after == np.random.random(), "numpy's global state is left as it was"
        env.close()
    assert np.array_equal(scenes[0][0], scenes[1][0]) and np.array_equal(scenes[0][1], scenes[1][1])


def test_frame_times_that_do_not_increase_fail_the_video_with_where():
    from pipeline.stage import StageError
    from stages.feasibility import check_increasing

    check_increasing("clip", np.arange(4), np.arange(4) / FPS)
    for bad in ([0.0, 0.1, 0.1, 0.2], [0.0, 0.1, float("nan"), 0.3]):
        with pytest.raises(
            StageError, match=r"clip: the trajectory's timestamp_s does not increase at frame 2"
        ) as error:
            check_increasing("clip", np.arange(4), np.array(bad))
        assert error.value.code == "bad_timestamps"


def test_the_replay_controller_moves_the_panda_as_robosuites_osc_pose_does(scene):
    """The OSC law the replay steps itself (``workers.robot.osc``) against robosuite's own ``env.step`` with
    the same absolute base-frame targets, from the same rest posture: the same motion, to rounding. (robosuite
    computes the first sub-step after ``set_robot_joint_positions`` from the state its controller saw before
    it; marking that state stale makes both start from the posture they were given.)"""
    from workers.robot.osc import PandaOSC
    from workers.robot.panda import EEF_SITE, seeded_scene

    kin, env_for = scene
    env = env_for(FPS)
    data = env.sim.data._data
    site = env.sim.model._model.site(EEF_SITE).id
    kin.set(kin.home)
    start_pos, start_rot = kin.eef_in_base()
    s = np.linspace(0.0, 1.0, 30)
    positions = start_pos + np.stack([0.12 * np.sin(np.pi * s), 0.08 * s, -0.08 * s], axis=1)
    rotations = Rotation.from_rotvec(np.outer(np.radians(40.0) * s, [0.0, 0.6, 0.8])).as_matrix() @ start_rot
    gripper = np.where(s < 0.5, 1.0, -1.0)

    def robosuite_path():
        with seeded_scene():
            env.reset()
        env.robots[0].set_robot_joint_positions(kin.home)
        env.robots[0].part_controllers["right"].new_update = True
        path = []
        for k in range(len(s)):
            env.step(np.concatenate([positions[k], Rotation.from_matrix(rotations[k]).as_rotvec(), [gripper[k]]]))
            path.append(np.concatenate([data.site_xpos[site], data.qpos[:9]]))
        return np.array(path)

    def own_path():
        with seeded_scene():
            env.reset()
        controller = PandaOSC(env)
        controller.reset(kin.home)
        path = []
        for k in range(len(s)):
            controller.step(positions[k], rotations[k], gripper[k])
            path.append(np.concatenate([data.site_xpos[site], data.qpos[:9]]))
        return np.array(path)

    reference, own = robosuite_path(), own_path()
    assert np.abs(reference[-1, :3] - reference[0, :3]).max() > 0.05  # the arm did move
    np.testing.assert_allclose(own[:, :10], reference[:, :10], atol=1e-9)  # end effector and arm joints
    np.testing.assert_allclose(own[:, 10:], reference[:, 10:], atol=1e-5)  # the fingers (contact, closing, opening)


def test_the_compiled_rotation_vector_matches_scipy_up_to_a_half_turn():
    """The IK's closed-form axis-angle (``workers.robot.kernels.rotation_vector``) against scipy, on random
    axes at random angles, at tiny ones and within 2e-3 of a half turn (where it reads the axis off the
    symmetric part)."""
    from workers.robot.kernels import rotation_vector

    rng = np.random.default_rng(3)
    axes = rng.normal(size=(600, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [rng.uniform(0.0, np.pi, 200), rng.uniform(0.0, 1e-6, 200), np.pi - rng.uniform(0.0, 2e-3, 200)]
    )
    for rotvec in axes * angles[:, None]:
        matrix = Rotation.from_rotvec(rotvec).as_matrix()
        np.testing.assert_allclose(rotation_vector(matrix), Rotation.from_matrix(matrix).as_rotvec(), atol=1e-8)


def test_the_replay_controller_refuses_scattered_model_indices():
    """The OSC loop cuts the arm's joints and actuators out of MuJoCo's arrays as slices; indices that are not
    consecutive (another robot model) are refused with what was found, not cut wrongly."""
    from workers.robot.osc import span

    assert span([3, 4, 5]) == slice(3, 6)
    with pytest.raises(ValueError, match=r"consecutive model indices, got \[0, 2, 3\]"):
        span([0, 2, 3])


def test_the_robot_view_draws_the_visual_meshes_not_robosuites_collision_geometry(scene):
    """robosuite puts each body's coarse collision shapes in geom group 0 (its own renderers hide them): the
    robot camera's images show the Panda's visual meshes, the table and the stand-in object, nothing of group 0."""
    from workers.mujoco_gl import import_mujoco
    from workers.robot.render import COLLISION_GROUP, RobotRenderer

    mujoco = import_mujoco()
    kin, _ = scene
    renderer = RobotRenderer(kin, 160, 120, camera="frontview")
    renderer.renderer.enable_segmentation_rendering()  # each pixel: the id and type of what was drawn there
    q = kin.data.qpos[kin.qpos_address].copy()
    kin.set(q)
    position, rotation = kin.eef_in_base()
    try:
        seen = renderer.render(q[None], position[None], rotation[None], np.ones(1), np.eye(3), np.zeros(3))[0]
    finally:
        renderer.close()
    geoms = np.unique(seen[..., 0][seen[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)])
    names = {kin.model.geom(int(g)).name for g in geoms}
    assert COLLISION_GROUP not in set(kin.model.geom_group[geoms].tolist()), sorted(names)
    assert {"table_visual", "cube_g0_vis"} <= names and sum(n.startswith("robot0_") for n in names) >= 5, names
