"""robot_view: the retargeted demonstration as the robot executes it, on robot time, with its camera view.

One row per robot time step k / ``fps`` from 0 until the robot reaches the last frame of the feasibility
check's (retimed) robot time (the last step holds it):
the joints along the retimed joint path (``workers.robot.replay.joint_path``, the path the OSC replay
tracked), the end effector there, the gripper command of the video frame that step replays (closed while
the hand holds the object, ``workers.export.gripper``), and the scene rendered offscreen
(``workers.robot.render``: the Panda, the table, a stand-in object in the gripper). This is what a robot
dataset's episode is made of: the LeRobot export takes its frames, state and action from here, so an
episode plays at the robot's pace, not the video's.

Outputs: ``robot_view.parquet`` (``ROBOT_VIEW_SCHEMA``) and ``robot_view.json`` (``RobotViewInfo``: the
camera's intrinsics and pose in the robot base frame).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.artifact import Artifact
from pipeline.stage import Resources, Stage, StageParams, VideoContext
from stages.anchor import WORLD
from stages.decode import VIDEO
from stages.feasibility import ROBOT, VERDICT
from stages.hands import HANDS, read_hands
from stages.mask import MASKS, read_masks
from workers.formats import (
    JOINTS7,
    QUAT,
    ROBOT_VIEW_SCHEMA,
    VEC3,
    FeasibilityVerdict,
    Pose,
    RobotViewInfo,
    column_array,
    fixed_list,
)

ROBOT_VIEW = Artifact("robot_view", "robot_view.parquet", ROBOT_VIEW_SCHEMA)
ROBOT_VIEW_INFO = Artifact("robot_view", "robot_view.json", RobotViewInfo)


class RobotViewParams(StageParams):
    fps: int = Field(20, gt=0, description="robot time steps per second (the dataset's fps; 20: the OSC rate)")
    image_size: tuple[int, int] = Field((320, 240), description="rendered image size (width, height)")
    camera: str = Field(
        "frontview", description="a camera of the robot scene, or 'placement' (the retargeting's, the video's view)"
    )
    jpeg_quality: int = Field(90, ge=1, le=100, description="JPEG quality of the stored images")


def nearest_frames(frame_times_s: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """For each of ``times_s``, the row of the nearest of ``frame_times_s`` (increasing); a tie goes to the earlier."""
    right = np.clip(np.searchsorted(frame_times_s, times_s), 1, len(frame_times_s) - 1)
    earlier = times_s - frame_times_s[right - 1] <= frame_times_s[right] - times_s + 1e-9
    rows: np.ndarray = np.where(earlier, right - 1, right)
    return rows


class RobotView(Stage):
    name = "robot_view"
    version = "3"
    inputs = (ROBOT, VERDICT, WORLD, VIDEO, MASKS, HANDS)
    outputs = (ROBOT_VIEW, ROBOT_VIEW_INFO)
    Params = RobotViewParams
    resources = Resources(num_cpus=1.0)
    params: RobotViewParams

    def setup(self) -> None:
        from workers.robot.panda import PandaKinematics, make_env
        from workers.robot.render import RobotRenderer

        self.env: Any = make_env(control_freq=20.0)
        self.kinematics = PandaKinematics.from_env(self.env)
        self.renderer = RobotRenderer(self.kinematics, *self.params.image_size, camera=self.params.camera)

    def teardown(self) -> None:
        if hasattr(self, "renderer"):
            self.renderer.close()
        if hasattr(self, "env"):
            self.env.close()

    def process(self, ctx: VideoContext) -> None:
        from workers.export.gripper import gripper_command, holding
        from workers.formats import encode_frame
        from workers.geometry.rotations import matrix_to_quat, quat_to_matrix
        from workers.robot.render import CameraPose, vertical_fov_deg
        from workers.robot.replay import joint_path

        p = self.params
        robot = ctx.inputs.read_table(ROBOT)
        verdict = ctx.inputs.read_json(VERDICT, FeasibilityVerdict)
        world = ctx.inputs.read_table(WORLD, columns=["frame_index", "timestamp_s"])
        video = ctx.inputs.read_table(VIDEO, columns=["fy", "height"]).to_pylist()[0]
        demonstration = world.column("timestamp_s").to_numpy().astype(np.float64)
        demonstration = demonstration - demonstration[0]
        robot_times = robot.column("timestamp_s").to_numpy()
        q = column_array(robot, "joint_pos_rad", (7,))

        # Steps k / fps until the robot reaches the last frame (the last step holds it): the whole demonstration.
        ticks = np.arange(int(np.ceil(float(robot_times[-1]) * p.fps - 1e-9)) + 1) / p.fps
        joints = joint_path(self.kinematics, q, demonstration, robot_times, ticks)
        replayed = np.interp(ticks, robot_times, demonstration)
        rows = nearest_frames(demonstration, replayed)
        hands = read_hands(ctx.inputs)
        command = gripper_command(holding(read_masks(ctx.inputs).masks, np.nan_to_num(hands.joints_px), hands.detected))
        gripper = command[rows]

        positions, rotations = np.zeros((len(ticks), 3)), np.zeros((len(ticks), 3, 3))
        for k, qk in enumerate(joints):
            self.kinematics.set(qk)
            positions[k], rotations[k] = self.kinematics.eef_in_base()
        camera = verdict.T_base_cam
        self.renderer.place(
            CameraPose(
                quat_to_matrix(np.array(camera.quat_xyzw)),
                np.array(camera.t_xyz_m),
                vertical_fov_deg(float(video["fy"]), int(video["height"])),
            )
        )
        grasp = verdict.T_eef_obj
        images = self.renderer.render(
            joints, positions, rotations, gripper, quat_to_matrix(np.array(grasp.quat_xyzw)), np.array(grasp.t_xyz_m)
        )
        frame_index = world.column("frame_index").to_numpy()[rows]
        ctx.output.write_table(
            ROBOT_VIEW,
            pa.Table.from_arrays(
                [
                    pa.array(ticks),
                    pa.array(replayed),
                    pa.array(frame_index.astype(np.int32)),
                    fixed_list(joints, JOINTS7),
                    fixed_list(matrix_to_quat(rotations), QUAT),
                    fixed_list(positions, VEC3),
                    pa.array(gripper.astype(np.float32)),
                    pa.array([encode_frame(image, p.jpeg_quality) for image in images], pa.binary()),
                ],
                schema=ROBOT_VIEW_SCHEMA,
            ),
        )
        pose = self.renderer.camera_pose()
        width, height = p.image_size
        fy = (height / 2.0) / np.tan(np.radians(pose.fovy_deg) / 2.0)
        ctx.output.write_json(
            ROBOT_VIEW_INFO,
            RobotViewInfo(
                camera=p.camera,
                width=width,
                height=height,
                fps=p.fps,
                intrinsics=(round(fy, 6), round(fy, 6), width / 2.0, height / 2.0),
                T_base_cam=Pose(
                    quat_xyzw=tuple(matrix_to_quat(pose.rotation).round(6).tolist()),
                    t_xyz_m=tuple(pose.translation.round(6).tolist()),
                ),
            ),
        )
        ctx.frames = len(ticks)
