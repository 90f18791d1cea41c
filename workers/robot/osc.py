"""The Panda's operational-space pose controller, stepped on the scene's MuJoCo model directly.

The dynamic check streams absolute end-effector targets to an OSC_POSE controller (Khatib's operational
space formulation, as robosuite configures it for the Panda: gains ``kp`` = 150 with critical damping,
position and orientation decoupled through their own operational-space inertias, gravity and Coriolis
compensation, a joint-space pull towards the reset posture in the null space, torques clipped to the
actuators' ranges, and the gripper's binary open / close command ramped over five control steps).
robosuite's ``env.step`` runs that law through several layers of Python objects at every physics
sub-step, 8-10x the cost of the physics itself; here it is one numba-compiled function on MuJoCo's
arrays, 1.0-1.4x (``bench/robot_checks.py``).

It reads its gains, joint and actuator indices, reference posture and sub-step count from the robosuite
environment, so it is the same controller on the same scene; ``tests/test_feasibility.py`` checks that
the two give the same motion for the same targets.
"""

from __future__ import annotations

import numba
import numpy as np

from workers.mujoco_gl import import_mujoco
from workers.robot.kernels import dot, spd_solve

NULLSPACE_KP = 10.0
"""Stiffness of the null-space pull towards the reset posture (robosuite's default)."""


@numba.njit(cache=True)
def osc_torques(
    full_mass: np.ndarray,
    full_jac: np.ndarray,
    dofs: tuple[int, int],
    qpos: np.ndarray,
    qvel: np.ndarray,
    qfrc_bias: np.ndarray,
    site_pos: np.ndarray,
    site_rot: np.ndarray,
    goal_pos: np.ndarray,
    goal_rot: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    posture: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
) -> np.ndarray:
    """The arm's joint torques of the decoupled OSC pose law, from the model's full joint-space inertia
    (nv x nv), the end effector's Jacobian (6 x nv, position rows first, world frame), the joint state
    and the Coriolis, centrifugal and gravity torques (MuJoCo's ``qfrc_bias``, compensated), cut to the
    arm's joints ``dofs`` (first, end: its qpos and qvel addresses coincide); the site's and the goal's
    world poses, the gains (6,), the joint posture the null space is pulled towards, and the actuators'
    torque range the result is clipped to."""
    first, end = dofs
    mass = full_mass[first:end, first:end].copy()
    jac = full_jac[:, first:end].copy()
    jac_t = jac.T.copy()
    q, qd, bias = qpos[first:end], qvel[first:end], qfrc_bias[first:end]
    error = np.empty(6)
    error[:3] = goal_pos - site_pos
    # The rotation from the site to the goal as the small-angle vector the law feeds back: half the
    # sum of the cross products of their columns, the axial vector of the skew part of goal site^T.
    turn = dot(goal_rot, site_rot.T.copy())
    error[3] = 0.5 * (turn[2, 1] - turn[1, 2])
    error[4] = 0.5 * (turn[0, 2] - turn[2, 0])
    error[5] = 0.5 * (turn[1, 0] - turn[0, 1])
    feedback = kp * error - kd * dot(jac, qd.reshape(-1, 1))[:, 0]
    # Operational-space inertias: position and orientation each through its own (decoupled), the
    # full one (6x6) for the null space.
    inertia_inv = dot(jac, spd_solve(mass, jac_t))
    wrench = np.empty((6, 1))
    wrench[:3] = spd_solve(inertia_inv[:3, :3].copy(), feedback[:3].reshape(3, 1))
    wrench[3:] = spd_solve(inertia_inv[3:, 3:].copy(), feedback[3:].reshape(3, 1))
    # The null-space pull: (I - J^T Lambda J M^-1) M u = M u - J^T Lambda J u for the joint command u.
    command = (NULLSPACE_KP * (posture - q) - 2.0 * np.sqrt(NULLSPACE_KP) * qd).reshape(-1, 1)
    nullspace = dot(mass, command) - dot(jac_t, spd_solve(inertia_inv, dot(jac, command)))
    tau = dot(jac_t, wrench)[:, 0] + bias + nullspace[:, 0]
    return np.minimum(np.maximum(tau, low), high)


def span(indices) -> slice:
    """The indices (consecutive, as a robot's joints and actuators are in its model) as a slice, so the
    arrays cut with it are views."""
    first, count = int(indices[0]), len(indices)
    if list(map(int, indices)) != list(range(first, first + count)):
        raise ValueError(f"expected consecutive model indices, got {list(indices)}")
    return slice(first, first + count)


class PandaOSC:
    """OSC_POSE control of the robosuite environment's Panda, without robosuite's step loop.

    ``step(position, rotation, gripper)`` takes a target in the robot's base frame and runs one control
    step (the environment's sub-steps of physics, the law recomputed before each). Observations,
    rewards and robosuite's bookkeeping are not computed: only the physics the controller drives."""

    def __init__(self, env):
        self.mujoco = import_mujoco()
        robot = env.robots[0]
        arm = robot.part_controllers["right"]
        hand = robot.part_controllers["right_gripper"]
        self.robot, self.arm = robot, arm
        self.model, self.data = env.sim.model._model, env.sim.data._data
        self.qpos, self.dofs = span(arm.qpos_index), span(arm.qvel_index)
        self.arm_actuators = span(robot._ref_actuators_indexes_dict["right"])
        self.hand_actuators = span(robot._ref_actuators_indexes_dict["right_gripper"])
        ranges = self.model.actuator_ctrlrange
        self.arm_low, self.arm_high = ranges[self.arm_actuators, 0].copy(), ranges[self.arm_actuators, 1].copy()
        self.hand_low, self.hand_high = ranges[self.hand_actuators, 0].copy(), ranges[self.hand_actuators, 1].copy()
        self.hand_mid = 0.5 * (np.asarray(hand.actuator_max) + np.asarray(hand.actuator_min))
        self.hand_half = 0.5 * (np.asarray(hand.actuator_max) - np.asarray(hand.actuator_min))
        self.kp, self.kd = np.asarray(arm.kp, float), np.asarray(arm.kd, float)
        self.gripper_step = float(robot.gripper["right"].speed)  # how far the command moves per control step
        self.site = self.model.site(arm.ref_name).id
        self.substeps = int(env.control_timestep / env.model_timestep)
        base_pos, base_rot = robot.composite_controller.get_controller_base_pose("right")
        self.base_pos, self.base_rot = np.asarray(base_pos, float), np.asarray(base_rot, float)
        nv = self.model.nv
        self._mass, self._jac = np.zeros((nv, nv)), np.zeros((6, nv))
        if self.qpos != self.dofs:
            raise ValueError("the arm's joint positions and velocities must share their model addresses")
        self._dofs = (self.dofs.start, self.dofs.stop)
        self.posture = np.zeros(self.dofs.stop - self.dofs.start)
        self.gripper_command = np.zeros(2)

    def reset(self, q0: np.ndarray) -> None:
        """The arm at rest at joint positions ``q0``; the null-space posture and gripper command as robosuite
        leaves them after ``env.reset()`` (its reset posture; the command open)."""
        self.posture = np.asarray(self.arm.initial_joint, float).copy()
        self.gripper_command = np.zeros(2) + np.asarray(self.robot.gripper["right"].current_action, float)
        self.robot.set_robot_joint_positions(q0)
        self.mujoco.mj_forward(self.model, self.data)

    def torques(self, goal_pos: np.ndarray, goal_rot: np.ndarray) -> np.ndarray:
        """The arm's joint torques (clipped to the actuators' range) towards the world-frame goal, on the
        current state (after ``mj_step1``)."""
        mujoco, model, data = self.mujoco, self.model, self.data
        mujoco.mj_fullM(model, self._mass, data.qM)
        mujoco.mj_jacSite(model, data, self._jac[:3], self._jac[3:], self.site)
        return osc_torques(
            self._mass,
            self._jac,
            self._dofs,
            data.qpos,
            data.qvel,
            data.qfrc_bias,
            data.site_xpos[self.site],
            data.site_xmat[self.site].reshape(3, 3),
            goal_pos,
            goal_rot,
            self.kp,
            self.kd,
            self.posture,
            self.arm_low,
            self.arm_high,
        )

    def step(self, position_base: np.ndarray, rotation_base: np.ndarray, gripper: float) -> None:
        """One control step towards the base-frame target (``gripper`` > 0 closes, < 0 opens)."""
        goal_pos = self.base_pos + self.base_rot @ position_base
        goal_rot = self.base_rot @ rotation_base
        self.gripper_command = np.clip(
            self.gripper_command + np.array([-1.0, 1.0]) * self.gripper_step * np.sign(gripper), -1.0, 1.0
        )
        mujoco, model, data = self.mujoco, self.model, self.data
        data.ctrl[self.hand_actuators] = np.clip(
            self.hand_mid + self.hand_half * self.gripper_command, self.hand_low, self.hand_high
        )
        for _ in range(self.substeps):
            mujoco.mj_step1(model, data)
            data.ctrl[self.arm_actuators] = self.torques(goal_pos, goal_rot)
            mujoco.mj_step2(model, data)


def warm() -> None:
    """Compile the law (or load it from numba's cache beside this module) with the argument types the
    replay passes, so that no run pays the compilation (seconds); ``make setup`` calls it."""
    nv = 9
    vector = np.zeros(nv)
    osc_torques(
        np.eye(nv), np.ones((6, nv)), (0, 7), vector, vector, vector,
        np.zeros(3), np.eye(3), np.ones(3), np.eye(3), np.ones(6), np.ones(6), np.zeros(7), -np.ones(7), np.ones(7),
    )  # fmt: skip
