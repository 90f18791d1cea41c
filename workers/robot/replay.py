"""Dynamic check: stream end-effector targets to the Panda's OSC_POSE controller in robosuite's scene
(absolute targets in the base frame, one per control step along the retimed joint path; the law is
``workers.robot.osc``, robosuite's OSC_POSE stepped on the scene's MuJoCo model) and record the tracking
error: per frame, the largest error of the control steps nearest to it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline import progress
from workers.robot.osc import PandaOSC
from workers.robot.panda import EEF_SITE, PandaKinematics, seeded_scene


@dataclass
class Replay:
    position_error_m: np.ndarray  # (T,) per frame
    rotation_error_rad: np.ndarray  # (T,)


def joint_path(
    kin: PandaKinematics, q: np.ndarray, demonstration_s: np.ndarray, times_s: np.ndarray, ticks_s: np.ndarray
) -> np.ndarray:
    """(K, 7) joint positions at robot times ``ticks_s`` along the retimed joint path: the cubic spline through
    the frames' IK solutions ``q`` over demonstration time, each tick's demonstration time interpolated from
    the frames' robot times ``times_s``; within the joint limits."""
    from scipy.interpolate import CubicSpline

    path = CubicSpline(demonstration_s, q, axis=0)
    return np.clip(path(np.interp(ticks_s, times_s, demonstration_s)), kin.lower, kin.upper)


def control_ticks(duration_s: float, rate_hz: float) -> np.ndarray:
    """Robot times k / rate_hz from 0 to ``duration_s``: the control steps, and the dataset's frames."""
    return np.arange(int(np.floor(duration_s * rate_hz + 1e-9)) + 1) / rate_hz


def control_targets(
    kin: PandaKinematics, q: np.ndarray, demonstration_s: np.ndarray, times_s: np.ndarray, control_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Control-step times and end-effector targets (positions, rotation matrices, base frame) along the
    joint path (``joint_path``, the path that was retimed). Forward kinematics of the joint path, not
    interpolation between frame poses, so a fast turn goes the way the joints go."""
    ticks = control_ticks(float(times_s[-1]), control_hz)
    joints = joint_path(kin, q, demonstration_s, times_s, ticks)
    positions, rotations = np.zeros((len(ticks), 3)), np.zeros((len(ticks), 3, 3))
    for k, qk in enumerate(joints):
        kin.set(qk)
        positions[k], rotations[k] = kin.eef_in_base()
    return ticks, positions, rotations


def replay(
    env,
    q0: np.ndarray,
    times_s: np.ndarray,
    ticks_s: np.ndarray,
    positions: np.ndarray,
    rotations: np.ndarray,
    gripper: float,
) -> Replay:
    """Stream the control steps' targets (at ``ticks_s``, ``env``'s control rate) from rest at joint
    positions ``q0``; errors per frame of robot time ``times_s``."""
    with seeded_scene():
        env.reset()
    controller = PandaOSC(env)
    controller.reset(q0)
    model, data = env.sim.model._model, env.sim.data._data
    site = model.site(EEF_SITE).id
    base = model.body("robot0_base").id
    base_pos, base_rot = data.xpos[base].copy(), data.xmat[base].reshape(3, 3).copy()
    count = len(ticks_s)
    reached_pos, reached_rot = np.zeros((count, 3)), np.zeros((count, 3, 3))
    for k in progress.track(range(count), unit="steps"):
        controller.step(positions[k], rotations[k], gripper)
        reached_pos[k] = data.site_xpos[site]
        reached_rot[k] = data.site_xmat[site].reshape(3, 3)
    pos_err = np.linalg.norm((reached_pos - base_pos) @ base_rot - positions, axis=1)
    rot_err = np.linalg.norm(
        Rotation.from_matrix(rotations @ reached_rot.transpose(0, 2, 1) @ base_rot).as_rotvec(), axis=1
    )
    # Each control step belongs to the frame nearest in time; a frame without one takes its nearest step's.
    owner = np.searchsorted((times_s[1:] + times_s[:-1]) / 2.0, ticks_s)
    frame_pos = np.full(len(times_s), -np.inf)
    frame_rot = np.full(len(times_s), -np.inf)
    np.maximum.at(frame_pos, owner, pos_err)
    np.maximum.at(frame_rot, owner, rot_err)
    nearest = np.clip(np.searchsorted(ticks_s, times_s), 0, count - 1)
    empty = ~np.isfinite(frame_pos)
    frame_pos[empty], frame_rot[empty] = pos_err[nearest[empty]], rot_err[nearest[empty]]
    return Replay(frame_pos, frame_rot)
