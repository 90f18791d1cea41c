"""lerobot: the corpus as a LeRobot v3.0 dataset (a corpus-level stage; ``compose export lerobot``).

One episode per video whose feasibility check passed (``include_failed`` adds the others). Per frame:
``observation.state`` = end-effector pose in the robot base frame (position m, quaternion xyzw) and
the gripper command (1 closed, -1 open) by default, or the 7 joint positions and the gripper with
``state: joints``; ``action[t]`` = ``observation.state[t + 1]`` (the commanded target of the next
step; the last frame holds); extra features ``observation.object_pose`` (T_cam_obj: position m,
quaternion xyzw), ``observation.hand_joints`` (21 x 3 camera metres, zeros without a hand) and
``observation.hand_detected``; the source frames as ``observation.images.<camera>`` (H.264,
letterboxed to ``image_size``). The task string is the video's prompt.

Outputs: ``dataset/`` (the dataset tree, see ``workers.export.lerobot``) and ``export.json``
(exported and skipped videos, with the reasons).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from pipeline.stage import CorpusContext, Resources, Stage, StageParams

NAMES_POSE = ["x", "y", "z", "qx", "qy", "qz", "qw"]


class LeRobotParams(StageParams):
    include_failed: bool = Field(False, description="also export videos whose feasibility check failed")
    state: Literal["eef_pose", "joints"] = Field("eef_pose", description="what observation.state and action hold")
    camera: str = Field("front", description="camera name: the video feature is observation.images.<camera>")
    image_size: tuple[int, int] = Field((320, 240), description="exported frame size (width, height), letterboxed")
    default_task: str = Field("manipulate the object", description="task string of videos without a prompt")
    robot_type: str = "panda"


def letterbox(image: np.ndarray, width: int, height: int) -> np.ndarray:
    import cv2

    scale = min(width / image.shape[1], height / image.shape[0])
    w, h = max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale))
    out = np.zeros((height, width, 3), np.uint8)
    x, y = (width - w) // 2, (height - h) // 2
    out[y : y + h, x : x + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return out


class LeRobot(Stage):
    name = "lerobot"
    version = "2"
    scope = "corpus"
    inputs = ("decode", "mask", "hands", "anchor", "feasibility")
    outputs = {"dataset/": None, "export.json": None}
    Params = LeRobotParams
    resources = Resources(num_cpus=1.0)
    params: LeRobotParams

    def process_corpus(self, ctx: CorpusContext) -> None:
        from stages.decode import read_frames_rgb
        from stages.mask import decode_mask
        from workers.export.gripper import gripper_command, holding
        from workers.export.lerobot import Episode, FeatureSpec, write_lerobot
        from workers.tables import NUM_JOINTS, column_array

        p = self.params
        exported, skipped = [], {}
        episodes: list[Episode] = []
        rates = []
        for video in sorted(ctx.videos, key=lambda v: v.video_id):
            vid = video.video_id
            missing = [n for n in self.inputs if vid not in ctx.inputs[n]]
            if missing:
                skipped[vid] = f"no finished {', '.join(missing)} output"
                continue
            verdict = ctx.inputs["feasibility"][vid].read_json("feasibility.json") or {}
            if not verdict.get("passed") and not p.include_failed:
                skipped[vid] = "feasibility failed: " + "; ".join(verdict.get("reasons", []))
                continue
            robot = ctx.inputs["feasibility"][vid].read_table("robot.parquet")
            trajectory = ctx.inputs["anchor"][vid].read_table("trajectory.parquet")
            hands = ctx.inputs["hands"][vid].read_table("hands.parquet")
            masks = [decode_mask(b) for b in ctx.inputs["mask"][vid].read_table("masks.parquet", columns=["mask_png"]).column("mask_png").to_pylist()]
            detected = hands.column("detected").to_numpy(zero_copy_only=False)
            joints_px = np.nan_to_num(column_array(hands, "joints_px", (NUM_JOINTS, 2)))
            gripper = gripper_command(holding(masks, joints_px, detected))[:, None]
            if p.state == "joints":
                state = np.hstack([column_array(robot, "joint_pos_rad", (7,)), gripper])
            else:
                state = np.hstack([column_array(robot, "eef_t_xyz_m", (3,)), column_array(robot, "eef_quat_xyzw", (4,)), gripper])
            action = np.vstack([state[1:], state[-1:]])
            object_pose = np.hstack([column_array(trajectory, "t_xyz_m", (3,)), column_array(trajectory, "quat_xyzw", (4,))])
            joints = np.nan_to_num(column_array(hands, "joints_cam_m", (NUM_JOINTS, 3))).reshape(len(hands), -1)
            timestamps = trajectory.column("timestamp_s").to_numpy()
            if len(timestamps) > 1:
                rates.append(1.0 / float(np.median(np.diff(timestamps))))
            decoded = ctx.inputs["decode"][vid]
            prompt = decoded.read_table("video.parquet", columns=["prompt"]).column("prompt")[0].as_py()
            width, height = p.image_size
            episodes.append(Episode(
                task=prompt or p.default_task,
                vectors={"observation.state": state, "action": action, "observation.object_pose": object_pose,
                         "observation.hand_joints": joints, "observation.hand_detected": detected.astype(np.float32)[:, None]},
                frames=lambda decoded=decoded, w=width, h=height: [letterbox(f, w, h) for f in read_frames_rgb(decoded)],
                source={"video_id": vid, "passed": bool(verdict.get("passed"))},
            ))
            exported.append(vid)
        state_names = [f"joint{k}" for k in range(1, 8)] + ["gripper"] if p.state == "joints" else NAMES_POSE + ["gripper"]
        features = {
            "observation.state": FeatureSpec(state_names), "action": FeatureSpec(state_names),
            "observation.object_pose": FeatureSpec(NAMES_POSE),
            "observation.hand_joints": FeatureSpec([f"j{j}_{a}" for j in range(NUM_JOINTS) for a in "xyz"]),
            "observation.hand_detected": FeatureSpec(["detected"]),
        }
        info = None
        if episodes:
            fps = int(round(float(np.median(rates)))) if rates else 30
            info = write_lerobot(lambda path, data: ctx.output.write_bytes(f"dataset/{path}", data), episodes, features, fps,
                                 p.camera, p.image_size, p.robot_type)
        ctx.output.write_json("export.json", {
            "exported": exported, "skipped": skipped, "total_frames": info["total_frames"] if info else 0,
            "fps": info["fps"] if info else None,
            "episodes": [{"episode_index": k, **e.source, "task": e.task, "length": e.length} for k, e in enumerate(episodes)],
        })
        ctx.frames = info["total_frames"] if info else 0
