"""Frames per second of the kinematic feasibility check and of the OSC replay, against the physics floor.

One smooth trajectory in front of the Panda (a 20 cm arc with a 60-degree turn), checked with the
grasp search off and on; the replay streams the same targets to the OSC_POSE controller, once through
the project's own stepping (``workers.robot.osc``, what the feasibility stage runs) and once through
robosuite's ``env.step`` (the baseline, same law, same scene). The floor is MuJoCo's physics alone for
the same simulated time (the control steps' sub-steps, no controller). Prints a Markdown table and
writes ``bench/results/robot_checks.json``.

    .venv/bin/python bench/robot_checks.py [--frames 240] [--fps 30]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from scipy.spatial.transform import Rotation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=240)
    parser.add_argument("--fps", type=float, default=30.0)
    args = parser.parse_args()

    from workers.robot.feasibility import FeasibilityParams, assess
    from workers.robot.ik import solve_trajectory
    from workers.robot.panda import ACCELERATION_LIMITS, VELOCITY_LIMITS, PandaKinematics, make_env
    from workers.robot.replay import control_targets, replay
    from workers.robot.retarget import eef_targets, grasp_candidates, object_in_base, place_camera
    from workers.robot.retiming import retime

    s = np.linspace(0.0, 1.0, args.frames)
    t_cam = np.stack([0.2 * np.sin(np.pi * s) * 0.5, -0.05 * s, 0.6 + 0.1 * s], axis=1)
    r_cam = Rotation.from_rotvec(np.outer(np.radians(60.0) * s, [0.0, 1.0, 0.0])).as_matrix()
    env = make_env(args.fps)
    kin = PandaKinematics.from_env(env)
    params = FeasibilityParams()
    placement = place_camera(t_cam, np.array(params.start_point_m), params.camera_pitch_deg, params.max_extent_m)
    r_base, t_base = object_in_base(placement, r_cam, t_cam)
    grasp = grasp_candidates(r_base[0], 1, (0.0,))[0]
    positions, rotations = eef_targets(r_base, t_base, grasp, np.zeros(3))

    started = time.perf_counter()
    ik = solve_trajectory(kin, positions, rotations)
    ik_s = time.perf_counter() - started
    from workers.geometry.rotations import matrix_to_quat
    from workers.robot.feasibility import Pose

    fixed = FeasibilityParams(dynamic=False, grasp=Pose(quat_xyzw=tuple(matrix_to_quat(grasp).tolist())))
    assess(kin, lambda fps: env, np.arange(8), np.arange(8) / args.fps, r_cam[:8], t_cam[:8], fixed)  # warm-up: imports
    started = time.perf_counter()
    assess(kin, lambda fps: env, np.arange(args.frames), s * (args.frames - 1) / args.fps, r_cam, t_cam, fixed)
    fixed_s = time.perf_counter() - started
    started = time.perf_counter()
    _, report = assess(
        kin,
        lambda fps: env,
        np.arange(args.frames),
        s * (args.frames - 1) / args.fps,
        r_cam,
        t_cam,
        FeasibilityParams(dynamic=False),
    )
    kinematic_s = time.perf_counter() - started
    times = np.arange(args.frames) / args.fps
    targets = control_targets(kin, ik.q, times, times, args.fps)
    replay(env, ik.q[0], times[:8], targets[0][:8], targets[1][:8], targets[2][:8], 1.0)  # warm-up: the compiled law
    started = time.perf_counter()
    tracked = replay(env, ik.q[0], times, *targets, 1.0)
    replay_s = time.perf_counter() - started
    started = time.perf_counter()
    robosuite_replay(env, ik.q[0], targets[1], targets[2])
    robosuite_s = time.perf_counter() - started
    floor_s = physics_floor(env, ik.q[0], len(targets[0]))
    started = time.perf_counter()
    retime(ik.q, np.arange(args.frames) / args.fps, VELOCITY_LIMITS, ACCELERATION_LIMITS)
    retime_s = time.perf_counter() - started

    rows = {
        "IK only (DLS, warm-started)": ik_s,
        "kinematic check, grasp given (IK, limits, collisions, rates)": fixed_s,
        "kinematic check with grasp search (24 candidates)": kinematic_s,
        "OSC_POSE replay, own stepping (control at the video rate)": replay_s,
        "OSC_POSE replay through robosuite's env.step (baseline)": robosuite_s,
        "physics floor (MuJoCo steps alone, same simulated time)": floor_s,
        "retiming to the joint limits (toppra)": retime_s,
    }
    print(f"Robot checks, {args.frames} frames at {args.fps:g} fps (one trajectory)\n")
    print("| part | frames / s | ms / frame |\n|---|---:|---:|")
    for name, seconds in rows.items():
        print(f"| {name} | {args.frames / seconds:.0f} | {1000 * seconds / args.frames:.2f} |")
    print(
        f"\nreplay / kinematic check per frame: {replay_s / fixed_s:.1f}x with the grasp given, "
        f"{replay_s / kinematic_s:.1f}x with the grasp search; kinematic check passed: {report.passed} "
        f"({'; '.join(report.reasons) or 'no reasons'}); "
        f"mean OSC tracking error {1000 * tracked.position_error_m.mean():.1f} mm"
    )
    print(
        f"replay: own {replay_s / floor_s:.1f}x the physics floor, robosuite's {robosuite_s / floor_s:.1f}x "
        f"({robosuite_s / replay_s:.1f}x slower); feasibility (kinematic check, grasp given, plus the replay) "
        f"{(fixed_s + replay_s) / floor_s:.1f}x the floor, "
        f"{(kinematic_s + replay_s) / floor_s:.1f}x with the grasp search"
    )
    os.makedirs("bench/results", exist_ok=True)
    with open("bench/results/robot_checks.json", "w") as f:
        json.dump({"frames": args.frames, "fps": args.fps, "seconds": rows}, f, indent=2)
    env.close()


def robosuite_replay(env, q0: np.ndarray, positions: np.ndarray, rotations: np.ndarray) -> None:
    """The baseline: the same targets through robosuite's own ``env.step`` (OSC_POSE, absolute, base frame)."""
    from workers.robot.panda import seeded_scene

    with seeded_scene():
        env.reset()
    env.robots[0].set_robot_joint_positions(q0)
    rotvecs = Rotation.from_matrix(rotations).as_rotvec()
    for position, rotvec in zip(positions, rotvecs):
        env.step(np.concatenate([position, rotvec, [1.0]]))


def physics_floor(env, q0: np.ndarray, control_steps: int) -> float:
    """Seconds of MuJoCo's physics alone (``mj_step``, no controller) for ``control_steps`` control steps."""
    import mujoco

    env.robots[0].set_robot_joint_positions(q0)
    model, data = env.sim.model._model, env.sim.data._data
    substeps = int(env.control_timestep / env.model_timestep)
    started = time.perf_counter()
    for _ in range(control_steps * substeps):
        mujoco.mj_step(model, data)
    return time.perf_counter() - started


if __name__ == "__main__":
    main()
