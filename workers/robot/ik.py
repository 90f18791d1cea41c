"""Damped least-squares inverse kinematics, one target per frame, warm-started from the last frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from workers.robot.panda import PandaKinematics


@dataclass(frozen=True)
class IKParams:
    damping: float = 0.05
    max_iterations: int = 60
    first_frame_iterations: int = 300
    position_tolerance_m: float = 5e-4
    rotation_tolerance_rad: float = 5e-3
    max_step_rad: float = 0.2


@dataclass
class IKResult:
    q: np.ndarray  # (T, 7)
    position_residual_m: np.ndarray  # (T,)
    rotation_residual_rad: np.ndarray  # (T,)
    manipulability: np.ndarray  # (T,) sqrt(det(J J^T))


def rotation_vector(m: np.ndarray) -> np.ndarray:
    """Axis-angle of a rotation matrix; closed form (the IK loop calls this thousands of times a video)."""
    cos = min(1.0, max(-1.0, (m[0, 0] + m[1, 1] + m[2, 2] - 1.0) / 2.0))
    axis = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    angle = float(np.arccos(cos))
    if angle < 1e-6:
        return axis / 2.0
    if angle > np.pi - 1e-3:
        return Rotation.from_matrix(m).as_rotvec()
    return axis * (angle / (2.0 * np.sin(angle)))


def pose_error(kin: PandaKinematics, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    current_p, current_r = kin.eef_in_base()
    return np.concatenate([position - current_p, rotation_vector(rotation @ current_r.T)])


def solve_frame(
    kin: PandaKinematics, q: np.ndarray, position: np.ndarray, rotation: np.ndarray, iterations: int, p: IKParams
) -> np.ndarray:
    q = q.copy()
    eye = np.eye(6) * p.damping**2
    for _ in range(iterations):
        kin.set(q)
        error = pose_error(kin, position, rotation)
        if np.linalg.norm(error[:3]) < p.position_tolerance_m and np.linalg.norm(error[3:]) < p.rotation_tolerance_rad:
            break
        jac = kin.jacobian_base()
        step = jac.T @ np.linalg.solve(jac @ jac.T + eye, error)
        largest = np.abs(step).max()
        if largest > p.max_step_rad:
            step *= p.max_step_rad / largest
        q = np.clip(q + step, kin.lower, kin.upper)
    return q


def solve_trajectory(
    kin: PandaKinematics,
    positions: np.ndarray,
    rotations: np.ndarray,
    params: IKParams = IKParams(),
    start: np.ndarray | None = None,
) -> IKResult:
    """IK for (T, 3) positions and (T, 3, 3) rotations of the end effector in the base frame."""
    count = len(positions)
    q = np.zeros((count, 7))
    pos_res, rot_res, manip = np.zeros(count), np.zeros(count), np.zeros(count)
    current = kin.home.copy() if start is None else start
    for t in range(count):
        current = solve_frame(
            kin,
            current,
            positions[t],
            rotations[t],
            params.first_frame_iterations if t == 0 else params.max_iterations,
            params,
        )
        kin.set(current)
        error = pose_error(kin, positions[t], rotations[t])
        jac = kin.jacobian_base()
        q[t] = current
        pos_res[t], rot_res[t] = np.linalg.norm(error[:3]), np.linalg.norm(error[3:])
        manip[t] = float(np.sqrt(max(0.0, np.linalg.det(jac @ jac.T))))
    return IKResult(q, pos_res, rot_res, manip)
