"""The robot camera view: the retargeted Panda rendered offscreen in MuJoCo, one image per robot time step.

The scene is the feasibility check's (robosuite's ``Lift``: the Panda, its gripper, the table). Each
image poses the arm at the step's joint positions, opens or closes the fingers with the gripper command
(closed: the fingers at the stand-in's sides) and carries the scene's cube as a stand-in for the object
at ``T_base_eef T_eef_obj`` (the grasp the retargeting chose; the video's object has no mesh to show).
The camera is one of the scene's named cameras (``frontview``, robosuite's view of the whole arm and
table, by default) or ``placement``: the retargeting's ``T_base_cam`` (the video's own viewpoint, scaled
with the path) with the video's vertical field of view; it looks along the base's +x from the robot's
side, so the arm hides much of the grasp. Only the visual meshes are drawn: robosuite puts every
body's collision geometry (coarse green shapes) in geom group 0 and hides that group in its own
renderers, and so does this one. Shadows and reflections are off: they cost a third of the time of
OSMesa's software renderer and say nothing a policy needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline import progress
from workers.robot.panda import PandaKinematics

PLACEMENT = "placement"
"""The camera name that means the retargeting's own camera placement (the video's viewpoint)."""
STAND_IN_JOINT = "cube_joint0"
STAND_IN_GEOM = "cube_g0"
FINGER_JOINTS = ("gripper0_right_finger_joint1", "gripper0_right_finger_joint2")
COLLISION_GROUP = 0
"""robosuite's geom group of collision geometry (its visual meshes are group 1)."""
OPENCV_TO_MUJOCO = np.diag([1.0, -1.0, -1.0])
"""OpenCV camera axes (x right, y down, z forward) to MuJoCo's (x right, y up, looking along -z)."""


@dataclass(frozen=True)
class CameraPose:
    """A camera in the robot base frame: OpenCV axes, with its vertical field of view."""

    rotation: np.ndarray  # R_base_cam
    translation: np.ndarray  # t_base_cam
    fovy_deg: float


def vertical_fov_deg(fy: float, height: int) -> float:
    """The vertical field of view of a pinhole camera with focal length ``fy`` pixels over ``height`` rows."""
    return float(np.degrees(2.0 * np.arctan2(height / 2.0, fy)))


class RobotRenderer:
    """Offscreen images of the scene's Panda at given joint positions (one renderer, reused for every video)."""

    def __init__(self, kin: PandaKinematics, width: int, height: int, camera: str = PLACEMENT):
        from workers.mujoco_gl import import_mujoco

        mujoco = import_mujoco()
        self.mujoco = mujoco
        self.kin = kin
        model = kin.model
        self.model = model
        names = [model.camera(k).name for k in range(model.ncam)]
        if camera != PLACEMENT and camera not in names:
            raise ValueError(f"no camera {camera!r} in the robot scene; choose {PLACEMENT!r} or one of {names}")
        self.camera = camera
        # The placement moves a world-fixed camera of the scene (frontview) to the video's viewpoint.
        self.camera_id = model.camera(camera if camera != PLACEMENT else "frontview").id
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        self.data = mujoco.MjData(model)
        self.renderer = mujoco.Renderer(model, height, width)
        self.options = mujoco.MjvOption()
        self.options.sitegroup[:] = 0  # robosuite's grip-site markers are for debugging, not for the view
        self.options.geomgroup[COLLISION_GROUP] = 0
        self.stand_in = int(model.joint(STAND_IN_JOINT).qposadr[0])
        half_width = float(model.geom(STAND_IN_GEOM).size[0])
        self.fingers = [int(model.joint(name).qposadr[0]) for name in FINGER_JOINTS]
        ranges = np.array([model.joint(name).range for name in FINGER_JOINTS])
        self.finger_open = np.array([ranges[0, 1], ranges[1, 0]])
        self.finger_closed = np.array([min(half_width, ranges[0, 1]), max(-half_width, ranges[1, 0])])

    def place(self, pose: CameraPose) -> None:
        """Put the placement camera at ``pose`` (base frame) in the scene's world."""
        if self.camera != PLACEMENT:
            return
        rotation = self.kin.base_rot @ pose.rotation @ OPENCV_TO_MUJOCO
        self.model.cam_pos[self.camera_id] = self.kin.base_rot @ pose.translation + self.kin.base_pos
        x, y, z, w = Rotation.from_matrix(rotation).as_quat()
        self.model.cam_quat[self.camera_id] = (w, x, y, z)
        self.model.cam_fovy[self.camera_id] = pose.fovy_deg

    def camera_pose(self) -> CameraPose:
        """The camera the images are rendered from, in the base frame with OpenCV axes (after ``render``)."""
        world_rotation = self.data.cam_xmat[self.camera_id].reshape(3, 3) @ OPENCV_TO_MUJOCO
        return CameraPose(
            self.kin.base_rot.T @ world_rotation,
            self.kin.base_rot.T @ (self.data.cam_xpos[self.camera_id] - self.kin.base_pos),
            float(self.model.cam_fovy[self.camera_id]),
        )

    def render(
        self,
        joints: np.ndarray,
        eef_positions: np.ndarray,
        eef_rotations: np.ndarray,
        gripper: np.ndarray,
        r_eef_obj: np.ndarray,
        t_eef_obj: np.ndarray,
    ) -> list[np.ndarray]:
        """(H, W, 3) uint8 RGB images, one per row of ``joints`` (K, 7), whose end-effector poses (base frame, the
        caller's forward kinematics) are ``eef_positions`` (K, 3) and ``eef_rotations`` (K, 3, 3), with ``gripper``
        (K,) in [-1, 1] (1 closed); the stand-in object held at ``T_eef_obj``."""
        mujoco, model, data = self.mujoco, self.model, self.data
        images = []
        steps = zip(joints, eef_positions, eef_rotations, gripper, strict=True)
        for q, p_eef, r_eef, command in progress.track(steps, len(joints), "steps"):
            r_obj = self.kin.base_rot @ r_eef @ r_eef_obj
            t_obj = self.kin.base_rot @ (r_eef @ t_eef_obj + p_eef) + self.kin.base_pos
            x, y, z, w = Rotation.from_matrix(r_obj).as_quat()
            data.qpos[self.kin.qpos_address] = q
            data.qpos[self.stand_in : self.stand_in + 7] = [*t_obj, w, x, y, z]
            closed = (float(command) + 1.0) / 2.0
            data.qpos[self.fingers] = closed * self.finger_closed + (1.0 - closed) * self.finger_open
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)  # cameras and lights follow their bodies
            self.renderer.update_scene(data, camera=self.camera_id, scene_option=self.options)
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                self.renderer.scene.flags[flag] = 0
            images.append(self.renderer.render().copy())
        return images

    def close(self) -> None:
        self.renderer.close()
