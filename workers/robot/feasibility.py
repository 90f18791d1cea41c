"""Retarget one object trajectory to a Franka Panda and check it kinematically and dynamically.

See ``stages.feasibility`` for what is checked and what the outputs hold.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from pydantic import BaseModel, ConfigDict, Field

from workers.formats import (
    JOINTS7,
    QUAT,
    ROBOT_SCHEMA,
    VEC3,
    FeasibilitySummary,
    FeasibilityVerdict,
    GraspScore,
    Pose,
    fixed_list,
)

__all__ = ["FeasibilityParams", "Pose", "assess"]


class FeasibilityParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    start_point_m: tuple[float, float, float] = Field(
        (0.45, 0.0, 0.15), description="where the trajectory starts, robot base frame"
    )
    camera_pitch_deg: float = Field(30.0, description="the placed camera looks along base +x, pitched down this much")
    max_extent_m: float = Field(
        0.35, gt=0, description="auto scale: positions shrink so the path stays within this distance of its start"
    )
    scale: float | None = Field(None, gt=0, description="position scale (None: auto)")
    camera: Pose | None = Field(None, description="manual T_base_cam (overrides the placement; scale still applies)")
    grasp: Pose | None = Field(None, description="manual T_eef_obj (overrides the grasp search)")
    grasp_spins: int = Field(8, ge=1, description="grasp orientations tried about the approach axis (evenly spaced)")
    grasp_tilts_deg: tuple[float, ...] = Field(
        (-30.0, 0.0, 30.0), description="tilts of the approach axis tried with each spin, degrees"
    )
    search_stride: int = Field(8, ge=1, description="the grasp search checks every N-th frame")
    position_tolerance_m: float = Field(0.01, gt=0, description="IK position residual above this: unreachable")
    rotation_tolerance_deg: float = Field(5.0, gt=0, description="IK rotation residual above this: unreachable")
    min_manipulability: float = Field(0.01, ge=0, description="below this: near-singular")
    time_scale: float = Field(
        1.0, gt=0, description="the robot's fastest pace: the demonstration played this many times slower"
    )
    retime: bool = Field(
        True,
        description="slow the robot down where the Panda's joint velocity / acceleration limits require (toppra); "
        "off: the demonstration's own timing (times time_scale), and limits it breaks fail the check",
    )
    tracking_retries: int = Field(
        3,
        ge=0,
        description="where the OSC cannot track the retimed path, retime twice as slow there, up to this often "
        "(not for a path that already fails the kinematic check: no timing would make it pass)",
    )
    tracking_slow_frames: int = Field(3, ge=0, description="frames either side of a badly tracked one also slowed")
    control_hz: float = Field(20.0, gt=0, description="OSC control rate of the dynamic check (robosuite's default)")
    dynamic: bool = Field(True, description="also replay in robosuite with OSC_POSE")
    tracking_position_tolerance_m: float = Field(
        0.03, gt=0, description="largest end-effector position error of the OSC replay, metres"
    )
    tracking_rotation_tolerance_deg: float = Field(
        10.0, gt=0, description="largest end-effector rotation error of the OSC replay, degrees"
    )
    gripper: float = Field(1.0, ge=-1, le=1, description="gripper command during the replay (1 closed, -1 open)")


def _pose(rotation: np.ndarray, translation: np.ndarray) -> Pose:
    from workers.geometry.rotations import matrix_to_quat

    return Pose(
        quat_xyzw=tuple(matrix_to_quat(rotation).round(6).tolist()),
        t_xyz_m=tuple(np.asarray(translation).round(6).tolist()),
    )


def slow_down_where(
    off: np.ndarray, q: np.ndarray, demonstration: np.ndarray, times: np.ndarray, margin: int
) -> np.ndarray:
    """The frames' robot times retimed with every interval within ``margin`` frames of a flagged frame at
    least twice as long as now, the others as long as now at least."""
    from workers.robot.panda import ACCELERATION_LIMITS, VELOCITY_LIMITS
    from workers.robot.retiming import retime

    steps = np.diff(times)
    near = np.convolve(off.astype(float), np.ones(2 * margin + 1), mode="same") > 0
    steps = np.where(near[:-1] | near[1:], 2.0 * steps, steps)
    return retime(q, demonstration, VELOCITY_LIMITS, ACCELERATION_LIMITS, least_steps_s=steps)


def assess(
    kin,
    env_for,
    frames: np.ndarray,
    timestamps: np.ndarray,
    r_cam_obj: np.ndarray,
    t_cam_obj: np.ndarray,
    p: FeasibilityParams,
) -> tuple[pa.Table, FeasibilityVerdict]:
    """Retarget and check one trajectory; returns the per-frame table and the verdict."""
    from workers.geometry.rotations import quat_to_matrix
    from workers.robot.checks import describe_runs, joint_rates, limit_reasons
    from workers.robot.ik import IKParams, solve_trajectory
    from workers.robot.panda import ACCELERATION_LIMITS, VELOCITY_LIMITS
    from workers.robot.replay import control_targets, replay
    from workers.robot.retarget import Placement, eef_targets, grasp_candidates, object_in_base, place_camera
    from workers.robot.retiming import RetimingError, retime

    count = len(frames)
    demonstration = np.asarray(timestamps, dtype=np.float64) - float(timestamps[0])

    placement = place_camera(t_cam_obj, np.array(p.start_point_m), p.camera_pitch_deg, p.max_extent_m, p.scale)
    if p.camera is not None:
        placement = Placement(quat_to_matrix(np.array(p.camera.quat_xyzw)), np.array(p.camera.t_xyz_m), placement.scale)
    r_base_obj, t_base_obj = object_in_base(placement, r_cam_obj, t_cam_obj)

    search = []
    if p.grasp is not None:
        r_eef_obj, t_eef_obj = quat_to_matrix(np.array(p.grasp.quat_xyzw)), np.array(p.grasp.t_xyz_m)
    else:
        t_eef_obj = np.zeros(3)
        candidates = grasp_candidates(r_base_obj[0], p.grasp_spins, tuple(p.grasp_tilts_deg))
        sparse = np.unique(np.r_[np.arange(0, count, p.search_stride), count - 1])
        coarse = IKParams(max_iterations=20, first_frame_iterations=150)
        for candidate in candidates:
            positions, rotations = eef_targets(r_base_obj[sparse], t_base_obj[sparse], candidate, t_eef_obj)
            result = solve_trajectory(kin, positions, rotations, coarse)
            reachable = (result.position_residual_m <= p.position_tolerance_m) & (
                np.degrees(result.rotation_residual_rad) <= p.rotation_tolerance_deg
            )
            search.append((float(reachable.mean()), float(result.manipulability.min())))
        best = max(range(len(candidates)), key=lambda k: search[k])
        r_eef_obj = candidates[best]

    positions, rotations = eef_targets(r_base_obj, t_base_obj, r_eef_obj, t_eef_obj)
    ik = solve_trajectory(kin, positions, rotations)
    rot_res_deg = np.degrees(ik.rotation_residual_rad)
    reachable = (ik.position_residual_m <= p.position_tolerance_m) & (rot_res_deg <= p.rotation_tolerance_deg)
    singular = ik.manipulability < p.min_manipulability
    margin = np.minimum(ik.q - kin.lower, kin.upper - ik.q).min(axis=1)
    collisions = np.array([kin.collisions(q) for q in ik.q])

    reasons = []
    times = demonstration * p.time_scale
    if p.retime:
        try:
            times = retime(ik.q, demonstration, VELOCITY_LIMITS, ACCELERATION_LIMITS, p.time_scale)
        except RetimingError as error:
            reasons.append(f"retiming failed: {error}")
    reasons += describe_runs("unreachable", frames, ~reachable)
    reasons += describe_runs("near-singular", frames, singular)
    reasons += describe_runs("self collision", frames, collisions[:, 0])
    reasons += describe_runs("table collision", frames, collisions[:, 1])
    # Slower retimings only where the OSC lags a path the Panda can follow; no timing makes any other pass,
    # so its one replay just records how it tracks.
    retries = p.tracking_retries if p.retime and not reasons else 0

    tracking_pos = np.full(count, np.nan)
    tracking_rot = np.full(count, np.nan)
    if p.dynamic:
        env = env_for(p.control_hz)
        for attempt in range(retries + 1):
            ticks, tick_positions, tick_rotations = control_targets(kin, ik.q, demonstration, times, p.control_hz)
            result = replay(env, ik.q[0], times, ticks, tick_positions, tick_rotations, p.gripper)
            tracking_pos, tracking_rot = result.position_error_m, np.degrees(result.rotation_error_rad)
            off = (tracking_pos > p.tracking_position_tolerance_m) | (tracking_rot > p.tracking_rotation_tolerance_deg)
            if not off.any() or attempt == retries:
                break
            try:
                times = slow_down_where(off, ik.q, demonstration, times, p.tracking_slow_frames)
            except RetimingError:
                break
        slower = f" (after {attempt} slower retimings there)" if attempt else ""
        reasons += [r + slower for r in describe_runs("OSC tracking error over tolerance", frames, off)]
    velocity, acceleration = joint_rates(ik.q, times)
    reasons += limit_reasons("velocity", "rad/s", velocity, VELOCITY_LIMITS, frames)
    reasons += limit_reasons("acceleration", "rad/s^2", acceleration, ACCELERATION_LIMITS, frames)

    from workers.geometry.rotations import matrix_to_quat

    robot_table = pa.Table.from_arrays(
        [
            pa.array(frames.astype(np.int32)),
            pa.array(times.astype(np.float64)),
            fixed_list(matrix_to_quat(rotations), QUAT),
            fixed_list(positions, VEC3),
            fixed_list(ik.q, JOINTS7),
            fixed_list(velocity, JOINTS7),
            pa.array(ik.position_residual_m),
            pa.array(rot_res_deg),
            pa.array(margin),
            pa.array(ik.manipulability),
            pa.array(reachable),
            pa.array(singular),
            pa.array(collisions[:, 0]),
            pa.array(collisions[:, 1]),
            pa.array(tracking_pos),
            pa.array(tracking_rot),
        ],
        schema=ROBOT_SCHEMA,
    )
    verdict = FeasibilityVerdict(
        passed=not reasons,
        reasons=reasons,
        retimed=bool(times[-1] > 1.01 * p.time_scale * demonstration[-1]),
        scale=placement.scale,
        T_base_cam=_pose(placement.rotation, placement.translation),
        T_eef_obj=_pose(r_eef_obj, t_eef_obj),
        grasp_search=[GraspScore(reachable_fraction=a, min_manipulability=b) for a, b in search],
        summary=FeasibilitySummary(
            max_position_residual_m=float(ik.position_residual_m.max()),
            max_rotation_residual_deg=float(rot_res_deg.max()),
            min_manipulability=float(ik.manipulability.min()),
            min_joint_limit_margin_rad=float(margin.min()),
            max_velocity_ratio=float((np.abs(velocity) / VELOCITY_LIMITS).max()),
            max_acceleration_ratio=float((np.abs(acceleration) / ACCELERATION_LIMITS).max()),
            demonstration_s=float(demonstration[-1]),
            duration_s=float(times[-1]),
            max_tracking_position_error_m=float(np.nanmax(tracking_pos)) if p.dynamic else None,
            mean_tracking_position_error_m=float(np.nanmean(tracking_pos)) if p.dynamic else None,
        ),
    )
    return robot_table, verdict
