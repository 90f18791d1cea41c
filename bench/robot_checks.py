"""Frames per second of the kinematic feasibility check and of the OSC replay, against the physics floor.

One smooth trajectory in front of the Panda (a 20 cm arc with a 60-degree turn), checked with the
grasp search off and on; the replay streams the same targets to the OSC_POSE controller, once through
the project's own stepping (``workers.robot.osc``, what the feasibility stage runs) and once through
robosuite's ``env.step`` (the baseline, same law, same scene). The floor is MuJoCo's physics alone for
the same simulated time (the control steps' sub-steps, no controller). Every part runs once per round,
``--repeats`` rounds: the table keeps each part's fastest round (as ``timeit`` advises: a shared machine
only ever adds time); the ratios to the floor are taken round by round, each against the same round's
floor, and given as median and range (single rounds on this 2-core machine spread from 1.5x to 5.3x
within one process). Prints a Markdown table and writes ``bench/results/robot_checks.json``.

    .venv/bin/python bench/robot_checks.py [--frames 240] [--fps 30] [--repeats 9]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from scipy.spatial.transform import Rotation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=240)
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=9, help="rounds: every part once per round")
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

    ik = solve_trajectory(kin, positions, rotations)
    from workers.geometry.rotations import matrix_to_quat
    from workers.robot.feasibility import Pose

    fixed = FeasibilityParams(dynamic=False, grasp=Pose(quat_xyzw=tuple(matrix_to_quat(grasp).tolist())))
    searched = FeasibilityParams(dynamic=False)
    assess(kin, lambda fps: env, np.arange(8), np.arange(8) / args.fps, r_cam[:8], t_cam[:8], fixed)  # warm-up: imports
    frames, stamps = np.arange(args.frames), s * (args.frames - 1) / args.fps
    times = np.arange(args.frames) / args.fps
    targets = control_targets(kin, ik.q, times, times, args.fps)
    replay(env, ik.q[0], times[:8], targets[0][:8], targets[1][:8], targets[2][:8], 1.0)  # warm-up: the compiled law
    ik_name = "IK only (DLS, warm-started)"
    fixed_name = "kinematic check, grasp given (IK, limits, collisions, rates)"
    search_name = "kinematic check with grasp search (24 candidates)"
    replay_name = "OSC_POSE replay, own stepping (control at the video rate)"
    robosuite_name = "OSC_POSE replay through robosuite's env.step (baseline)"
    floor_name = "physics floor (MuJoCo steps alone, same simulated time)"
    retime_name = "retiming to the joint limits (toppra)"
    parts: dict[str, Callable[[], object]] = {
        ik_name: lambda: solve_trajectory(kin, positions, rotations),
        fixed_name: lambda: assess(kin, lambda fps: env, frames, stamps, r_cam, t_cam, fixed),
        search_name: lambda: assess(kin, lambda fps: env, frames, stamps, r_cam, t_cam, searched),
        replay_name: lambda: replay(env, ik.q[0], times, *targets, 1.0),
        robosuite_name: lambda: robosuite_replay(env, ik.q[0], targets[1], targets[2]),
        floor_name: lambda: physics_steps(env, ik.q[0], len(targets[0])),
        retime_name: lambda: retime(ik.q, times, VELOCITY_LIMITS, ACCELERATION_LIMITS),
    }
    timings: dict[str, list[float]] = {name: [] for name in parts}
    results: dict[str, object] = {}
    for _ in range(max(1, args.repeats)):  # every part once per round, so each round's ratios share one machine state
        for name, run in parts.items():
            started = time.perf_counter()
            results[name] = run()
            timings[name].append(time.perf_counter() - started)
    _, report = cast(tuple, results[search_name])
    tracked = cast(Any, results[replay_name])
    seconds = {name: np.array(t) for name, t in timings.items()}
    rows = {name: float(t.min()) for name, t in seconds.items()}
    fixed_s, kinematic_s, replay_s = (rows[n] for n in (fixed_name, search_name, replay_name))
    per_round = {
        "replay": seconds[replay_name] / seconds[floor_name],
        "robosuite": seconds[robosuite_name] / seconds[floor_name],
        "feasibility, grasp given": (seconds[fixed_name] + seconds[replay_name]) / seconds[floor_name],
        "feasibility with the grasp search": (seconds[search_name] + seconds[replay_name]) / seconds[floor_name],
    }

    print(
        f"Robot checks, {args.frames} frames at {args.fps:g} fps (one trajectory, fastest of {args.repeats} rounds)\n"
    )
    print("| part | frames / s | ms / frame |\n|---|---:|---:|")
    for name, best in rows.items():
        print(f"| {name} | {args.frames / best:.0f} | {1000 * best / args.frames:.2f} |")
    print(
        f"\nreplay / kinematic check per frame: {replay_s / fixed_s:.1f}x with the grasp given, "
        f"{replay_s / kinematic_s:.1f}x with the grasp search; kinematic check passed: {report.passed} "
        f"({'; '.join(report.reasons) or 'no reasons'}); "
        f"mean OSC tracking error {1000 * tracked.position_error_m.mean():.1f} mm"
    )
    print(
        "times the physics floor, each round against its own floor (median [min, max] over "
        f"{len(seconds[floor_name])} rounds): "
        + "; ".join(f"{name} {np.median(r):.1f}x [{r.min():.1f}, {r.max():.1f}]" for name, r in per_round.items())
    )
    os.makedirs("bench/results", exist_ok=True)
    with open("bench/results/robot_checks.json", "w") as f:
        json.dump(
            {
                "frames": args.frames,
                "fps": args.fps,
                "seconds": {name: t.tolist() for name, t in seconds.items()},
                "over_floor": {name: r.tolist() for name, r in per_round.items()},
            },
            f,
            indent=2,
        )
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


def physics_steps(env, q0: np.ndarray, control_steps: int) -> None:
    """MuJoCo's physics alone (``mj_step``, no controller) for ``control_steps`` control steps: the floor."""
    import mujoco

    env.robots[0].set_robot_joint_positions(q0)
    model, data = env.sim.model._model, env.sim.data._data
    for _ in range(control_steps * int(env.control_timestep / env.model_timestep)):
        mujoco.mj_step(model, data)


if __name__ == "__main__":
    main()
