"""mcap: one ``<video_id>.mcap`` per video for Foxglove (camera, object pose, hand skeleton, object
points, alpha and joint weights, and the end effector when retargeted); see
``workers.export.mcap_writer`` for the topics."""

from __future__ import annotations

import os
import tempfile

import numpy as np

from pipeline.stage import Resources, Stage, StageParams, VideoContext


class Mcap(Stage):
    name = "mcap"
    version = "1"
    inputs = ("decode", "hands", "pointmap", "compose", "anchor", "feasibility")
    outputs = {"video.mcap": None}
    Params = StageParams
    resources = Resources(num_cpus=0.5)

    def process(self, ctx: VideoContext) -> None:
        from workers.export.mcap_writer import VideoStreams, write_video_mcap
        from workers.tables import NUM_JOINTS, column_array

        frames = ctx.inputs["decode"].read_table("frames.parquet", columns=["frame_index", "timestamp_s", "jpeg"])
        trajectory = ctx.inputs["anchor"].read_table("trajectory.parquet")
        hands = ctx.inputs["hands"].read_table("hands.parquet")
        points = ctx.inputs["pointmap"].read_table("points.parquet", columns=["points_xyz_m"])
        pairs = ctx.inputs["compose"].read_table("pairs.parquet")
        robot = ctx.inputs["feasibility"].read_table("robot.parquet")
        verdict = ctx.inputs["feasibility"].read_json("feasibility.json") or {}
        camera = verdict.get("T_base_cam")
        streams = VideoStreams(
            timestamps_s=frames.column("timestamp_s").to_numpy(), frame_index=frames.column("frame_index").to_numpy(),
            jpegs=frames.column("jpeg").to_pylist(),
            object_quat_xyzw=column_array(trajectory, "quat_xyzw", (4,)), object_t_m=column_array(trajectory, "t_xyz_m", (3,)),
            joints_cam_m=column_array(hands, "joints_cam_m", (NUM_JOINTS, 3)),
            points=[np.asarray(p, np.float32) for p in points.column("points_xyz_m").to_pylist()],
            alpha=pairs.column("alpha").to_numpy(), joint_weights=column_array(pairs, "joint_weights", (NUM_JOINTS,)),
            base_cam=(np.array(camera["quat_xyzw"]), np.array(camera["t_xyz_m"])) if camera else None,
            eef_quat_xyzw=column_array(robot, "eef_quat_xyzw", (4,)), eef_t_m=column_array(robot, "eef_t_xyz_m", (3,)),
        )
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "video.mcap")
            write_video_mcap(path, streams)
            with open(path, "rb") as f:
                ctx.output.write_bytes("video.mcap", f.read())
        ctx.frames = len(frames)
