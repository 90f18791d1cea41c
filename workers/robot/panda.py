"""The Franka Panda of robosuite's ``Lift`` scene, for kinematic checks in plain MuJoCo and
OSC replay in robosuite: one scene per worker, so both checks use the same model, end effector
(the gripper's grip site, which robosuite's OSC controls) and table.

Published Franka limits (Franka Emika, "Robot and interface specifications"): joint velocity
2.175 rad/s for joints 1-4 and 2.61 rad/s for joints 5-7; joint acceleration 15, 7.5, 10, 12.5,
15, 20, 20 rad/s^2.
"""

from __future__ import annotations

import importlib.util
import logging
import sys
import types
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
ACCELERATION_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
ARM_JOINTS = tuple(f"robot0_joint{k}" for k in range(1, 8))
EEF_SITE = "gripper0_right_grip_site"
BASE_BODY = "robot0_base"
TABLE_GEOM = "table_collision"


class _ToDebugLog(logging.Filter):
    """Passes robosuite's records on to this project's log (``compose.robosuite``) at debug level."""

    def filter(self, record: logging.LogRecord) -> bool:
        logging.getLogger("compose.robosuite").debug("%s", record.getMessage())
        return False


def import_robosuite():
    """robosuite, imported quietly. Its import prints notes to the console that are not ours to act on
    (no private macro file, optional robot models and mink absent) and every scene one more (the
    controller config loaded): its logger's console handler is turned off the documented way (its
    ``CONSOLE_LOGGING_LEVEL`` macro, set to None, as a private macro file would; a user's own
    ``macros_private.py`` wins), and its records reach this project's log at debug level (``-v``)."""
    if "robosuite" not in sys.modules:
        spec = importlib.util.find_spec("robosuite")
        locations = list(spec.submodule_search_locations or []) if spec else []
        if not any((Path(folder) / "macros_private.py").exists() for folder in locations):
            private = types.ModuleType("robosuite.macros_private")
            private.CONSOLE_LOGGING_LEVEL = None  # type: ignore[attr-defined]
            sys.modules.setdefault("robosuite.macros_private", private)
        logging.getLogger("robosuite_logs").addFilter(_ToDebugLog())
    from workers.mujoco_gl import import_mujoco

    import_mujoco()
    import robosuite

    return robosuite


SCENE_SEED = 0
"""robosuite draws the Lift cube's size (when the scene is built) and its place (at every reset) from numpy's
global generator; both are drawn from this seed instead, so the scene is the same in every process."""


@contextmanager
def seeded_scene(seed: int = SCENE_SEED) -> Iterator[None]:
    """Run robosuite's scene randomness (``make_env``, ``env.reset()``) from ``seed``; numpy's global state is
    restored afterwards, so nothing else's randomness changes."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def make_env(control_freq: float):
    """robosuite Lift with a Panda under absolute OSC_POSE control in the base frame, headless; the same
    scene in every process (``seeded_scene``)."""
    suite = import_robosuite()
    from robosuite.controllers import load_composite_controller_config

    config = load_composite_controller_config(controller="BASIC", robot="Panda")
    config["body_parts"] = {"right": config["body_parts"]["right"]}
    arm = config["body_parts"]["right"]
    arm["input_type"] = "absolute"
    arm["input_ref_frame"] = "base"
    with seeded_scene():
        return suite.make(
            "Lift",
            robots="Panda",
            controller_configs=config,
            has_renderer=False,
            has_offscreen_renderer=False,
            use_camera_obs=False,
            control_freq=control_freq,
            ignore_done=True,
            hard_reset=False,
        )


@dataclass
class PandaKinematics:
    """Forward kinematics, Jacobians and collisions of the scene's Panda on a private MjData."""

    model: object
    data: object
    qpos_address: np.ndarray
    dof_address: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    site: int
    base_pos: np.ndarray
    base_rot: np.ndarray
    robot_geoms: np.ndarray
    arm_geoms: np.ndarray
    table_geom: int
    home: np.ndarray

    def __post_init__(self) -> None:
        ngeom = self.model.ngeom  # type: ignore[attr-defined]
        self._robot_geom, self._arm_geom = np.zeros(ngeom, bool), np.zeros(ngeom, bool)
        self._robot_geom[self.robot_geoms], self._arm_geom[self.arm_geoms] = True, True

    @classmethod
    def from_env(cls, env) -> PandaKinematics:
        import mujoco

        model = env.sim.model._model
        data = mujoco.MjData(model)
        joints = [model.joint(name) for name in ARM_JOINTS]
        mujoco.mj_forward(model, data)
        base = model.body(BASE_BODY).id
        robot_bodies = {b for b in range(model.nbody) if model.body(b).name.startswith(("robot0_", "gripper0_"))}
        geoms = np.array(
            [
                g
                for g in range(model.ngeom)
                if model.geom_bodyid[g] in robot_bodies and (model.geom_contype[g] or model.geom_conaffinity[g])
            ]
        )
        arm = np.array([g for g in geoms if model.body(model.geom_bodyid[g]).name.startswith("robot0_")])
        return cls(
            model=model,
            data=data,
            qpos_address=np.array([j.qposadr[0] for j in joints]),
            dof_address=np.array([j.dofadr[0] for j in joints]),
            lower=np.array([j.range[0] for j in joints]),
            upper=np.array([j.range[1] for j in joints]),
            site=model.site(EEF_SITE).id,
            base_pos=data.xpos[base].copy(),
            base_rot=data.xmat[base].reshape(3, 3).copy(),
            robot_geoms=geoms,
            arm_geoms=arm,
            table_geom=model.geom(TABLE_GEOM).id,
            home=np.array(env.robots[0].init_qpos, dtype=np.float64),
        )

    def set(self, q: np.ndarray) -> None:
        import mujoco

        self.data.qpos[self.qpos_address] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def eef_in_base(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of the end-effector site in the robot base frame, at the last ``set``."""
        pos = self.data.site_xpos[self.site]
        rot = self.data.site_xmat[self.site].reshape(3, 3)
        return self.base_rot.T @ (pos - self.base_pos), self.base_rot.T @ rot

    def jacobian_base(self) -> np.ndarray:
        """(6, 7) geometric Jacobian (linear; angular) of the site in the base frame, at the last ``set``."""
        import mujoco

        jacp = np.zeros((3, self.model.nv))
        jacr = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jacp, jacr, self.site)
        return np.vstack([self.base_rot.T @ jacp[:, self.dof_address], self.base_rot.T @ jacr[:, self.dof_address]])

    def collisions(self, q: np.ndarray) -> tuple[bool, bool]:
        """(self collision, table collision) of the arm and gripper at ``q``.

        Self collision is an arm link touching another link or the gripper; the gripper's fingers
        touching each other (they do when closed) is not one.
        """
        import mujoco

        self.data.qpos[self.qpos_address] = q
        mujoco.mj_kinematics(self.model, self.data)  # poses, then contacts: all that collision needs
        mujoco.mj_collision(self.model, self.data)
        contacts = self.data.contact
        touching = contacts.dist <= 0
        a, b = contacts.geom1[touching], contacts.geom2[touching]
        robot, arm = self._robot_geom, self._arm_geom
        self_hit = bool((robot[a] & robot[b] & (arm[a] | arm[b])).any())
        table_hit = bool(((robot[a] & (b == self.table_geom)) | (robot[b] & (a == self.table_geom))).any())
        return self_hit, table_hit
