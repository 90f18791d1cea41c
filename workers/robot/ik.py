"""Damped least-squares inverse kinematics, one target per frame, warm-started from the last frame."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from workers.robot.kernels import dot, rotation_vector, spd_solve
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


@numba.njit(cache=True)
def base_pose_error(
    site_pos: np.ndarray,
    site_rot: np.ndarray,
    base_pos: np.ndarray,
    base_rot: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray,
) -> np.ndarray:
    """(6,) error of the end effector's world pose (``site_pos``, ``site_rot``) against a target in the
    base frame: the position difference, then the rotation vector of ``rotation current^T``."""
    base_t = base_rot.T.copy()
    current_p = dot(base_t, (site_pos - base_pos).reshape(3, 1))[:, 0]
    current_r = dot(base_t, site_rot)
    error = np.empty(6)
    error[:3] = position - current_p
    error[3:] = rotation_vector(dot(rotation, current_r.T.copy()))
    return error


@numba.njit(cache=True)
def within(error: np.ndarray, position_tolerance: float, rotation_tolerance: float) -> bool:
    """Whether a pose error (position, rotation vector) is inside both tolerances."""
    return bool(
        np.sqrt((error[:3] ** 2).sum()) < position_tolerance and np.sqrt((error[3:] ** 2).sum()) < rotation_tolerance
    )


@numba.njit(cache=True)
def dls_step(
    jacp: np.ndarray,
    jacr: np.ndarray,
    dofs: np.ndarray,
    base_rot: np.ndarray,
    error: np.ndarray,
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    damping: float,
    max_step: float,
) -> np.ndarray:
    """One damped least-squares step ``J^T (J J^T + damping^2 I)^-1 error`` from ``q`` (the world-frame
    Jacobian rows of MuJoCo cut to the arm's ``dofs`` and turned into the base frame), its largest
    joint change capped at ``max_step``, clipped to the joint limits."""
    base_t = base_rot.T.copy()
    jac = np.empty((6, len(dofs)))
    jac[:3] = dot(base_t, jacp[:, dofs])
    jac[3:] = dot(base_t, jacr[:, dofs])
    system = dot(jac, jac.T.copy())
    for i in range(6):
        system[i, i] += damping * damping
    step = dot(jac.T.copy(), spd_solve(system, error.reshape(6, 1)))[:, 0]
    largest = np.abs(step).max()
    if largest > max_step:
        step *= max_step / largest
    return np.minimum(np.maximum(q + step, lower), upper)


def pose_error(kin: PandaKinematics, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The end effector's pose error (at the last ``kin.set``) against a base-frame target."""
    site = kin.site
    return base_pose_error(
        kin.data.site_xpos[site], kin.data.site_xmat[site].reshape(3, 3), kin.base_pos, kin.base_rot, position, rotation
    )


def solve_frame(
    kin: PandaKinematics, q: np.ndarray, position: np.ndarray, rotation: np.ndarray, iterations: int, p: IKParams
) -> np.ndarray:
    import mujoco

    model, data = kin.model, kin.data
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    dofs = np.asarray(kin.dof_address, np.int64)
    q = q.copy()
    for _ in range(iterations):
        kin.set(q)
        error = pose_error(kin, position, rotation)
        if within(error, p.position_tolerance_m, p.rotation_tolerance_rad):
            break
        mujoco.mj_jacSite(model, data, jacp, jacr, kin.site)
        q = dls_step(jacp, jacr, dofs, kin.base_rot, error, q, kin.lower, kin.upper, p.damping, p.max_step_rad)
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


def warm() -> None:
    """Compile the IK's kernels (or load them from numba's cache) with the argument types the IK passes;
    ``make setup`` calls it."""
    eye, vector = np.eye(3), np.zeros(3)
    within(base_pose_error(vector, eye, vector, eye, vector, eye), 5e-4, 5e-3)
    dls_step(
        np.ones((3, 9)), np.ones((3, 9)), np.arange(7), eye, np.ones(6), np.zeros(7), -np.ones(7), np.ones(7), 0.05, 0.2
    )
