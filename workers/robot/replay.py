"""Dynamic check: stream the end-effector targets to robosuite's OSC_POSE controller (absolute
targets in the base frame, one per video frame at the video's rate) and record the tracking error."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from workers.robot.panda import EEF_SITE


@dataclass
class Replay:
    position_error_m: np.ndarray  # (T,)
    rotation_error_rad: np.ndarray  # (T,)
    positions: np.ndarray  # (T, 3) reached, base frame


def replay(env, q0: np.ndarray, positions: np.ndarray, rotations: np.ndarray, gripper: float) -> Replay:
    env.reset()
    env.robots[0].set_robot_joint_positions(q0)
    env.sim.forward()
    model, data = env.sim.model._model, env.sim.data._data
    site = model.site(EEF_SITE).id
    base = model.body("robot0_base").id
    base_pos, base_rot = data.xpos[base].copy(), data.xmat[base].reshape(3, 3).copy()
    count = len(positions)
    pos_err, rot_err, reached = np.zeros(count), np.zeros(count), np.zeros((count, 3))
    for t in range(count):
        action = np.concatenate([positions[t], Rotation.from_matrix(rotations[t]).as_rotvec(), [gripper]])
        env.step(action)
        p = base_rot.T @ (data.site_xpos[site] - base_pos)
        r = base_rot.T @ data.site_xmat[site].reshape(3, 3)
        reached[t] = p
        pos_err[t] = np.linalg.norm(p - positions[t])
        rot_err[t] = np.linalg.norm(Rotation.from_matrix(rotations[t] @ r.T).as_rotvec())
    return Replay(pos_err, rot_err, reached)
