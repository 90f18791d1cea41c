"""mcap: one MCAP file per video for Foxglove (camera and its motion, object pose, hand skeleton, object points,
alpha and joint weights, the per-frame confidence, the end effector when retargeted, and the ground-truth
object pose when the corpus has one), on the capture's clock when the manifest gives the video's
``start_time``; see
``workers.export.mcap_writer`` for the topics. ``compose export mcap`` publishes them as ``<video_id>.mcap``."""

from __future__ import annotations

import os
import tempfile

import numpy as np

from pipeline.artifact import Artifact
from pipeline.stage import PublishContext, Resources, Stage, StageError, StageParams, VideoContext
from stages.anchor import FINAL
from stages.compose import PAIRS
from stages.decode import FRAMES, VIDEO
from stages.feasibility import ROBOT, VERDICT
from stages.hands import HANDS
from stages.pointmap import POINTS, read_camera_motion
from workers.formats import FeasibilityVerdict, column_array
from workers.geometry.hand import NUM_JOINTS

MCAP = Artifact("mcap", "video.mcap")


class Mcap(Stage):
    name = "mcap"
    version = "5"
    inputs = (FRAMES, VIDEO, HANDS, POINTS, PAIRS, FINAL, ROBOT, VERDICT)
    outputs = (MCAP,)
    Params = StageParams
    resources = Resources(num_cpus=0.5)

    def side_inputs(self) -> tuple[str, ...]:
        return ("gt_uri", "start_time")

    def process(self, ctx: VideoContext) -> None:
        from workers.export.mcap_writer import VideoStreams, write_video_mcap

        frames = ctx.inputs.read_table(FRAMES, columns=["frame_index", "timestamp_s", "jpeg"])
        video = ctx.inputs.read_table(VIDEO, columns=["fx", "fy", "cx", "cy", "width", "height"]).to_pylist()[0]
        trajectory = ctx.inputs.read_table(FINAL)
        hands = ctx.inputs.read_table(HANDS)
        points = ctx.inputs.read_table(POINTS, columns=["points_xyz_m"])
        cam_quat_xyzw, cam_t_m = read_camera_motion(ctx.inputs) or (None, None)
        pairs = ctx.inputs.read_table(PAIRS)
        robot = ctx.inputs.read_table(ROBOT)
        camera = ctx.inputs.read_json(VERDICT, FeasibilityVerdict).T_base_cam
        streams = VideoStreams(
            timestamps_s=frames.column("timestamp_s").to_numpy(),
            frame_index=frames.column("frame_index").to_numpy(),
            jpegs=frames.column("jpeg").to_pylist(),
            object_quat_xyzw=column_array(trajectory, "quat_xyzw", (4,)),
            object_t_m=column_array(trajectory, "t_xyz_m", (3,)),
            joints_cam_m=column_array(hands, "joints_cam_m", (NUM_JOINTS, 3)),
            points=[np.asarray(p, np.float32) for p in points.column("points_xyz_m").to_pylist()],
            intrinsics=(video["fx"], video["fy"], video["cx"], video["cy"]),
            image_size=(video["width"], video["height"]),
            alpha=pairs.column("alpha").to_numpy(),
            joint_weights=column_array(pairs, "joint_weights", (NUM_JOINTS,)),
            base_cam=(np.array(camera.quat_xyzw), np.array(camera.t_xyz_m)),
            cam_quat_xyzw=cam_quat_xyzw,
            cam_t_m=cam_t_m,
            eef_quat_xyzw=column_array(robot, "eef_quat_xyzw", (4,)),
            eef_t_m=column_array(robot, "eef_t_xyz_m", (3,)),
            confidence=trajectory.column("confidence").to_numpy(),
            rotation_sigma_deg=trajectory.column("rotation_sigma_deg").to_numpy(),
            confidence_cue=trajectory.column("confidence_cue").to_pylist(),
            start_ns=ctx.video.start_ns,
        )
        if ctx.video.gt_uri is not None:
            from workers.datasets.gt_corpus import GroundTruth

            source_frames = trajectory.column("source_frame_index").to_numpy()
            try:
                truth = GroundTruth.of(ctx.video, "the MCAP's ground-truth channel").poses_at(source_frames)
            except (ValueError, OSError) as exc:
                raise StageError(
                    "bad_ground_truth",
                    f"{ctx.video.video_id}: its gt_uri {ctx.video.gt_uri!r} cannot be read at the video's frames "
                    f"({exc}); fix the ground truth or drop the manifest's gt_uri",
                ) from exc
            streams.gt_quat_xyzw, streams.gt_t_m, streams.gt_valid = truth.quat_xyzw, truth.t_xyz_m, truth.valid
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "video.mcap")
            write_video_mcap(path, streams)
            with open(path, "rb") as f:
                ctx.output.write_bytes(MCAP, f.read())
        ctx.frames = len(frames)

    def publish(self, ctx: PublishContext) -> list[str]:
        for video_id, slot in sorted(ctx.videos.items()):
            with open(os.path.join(ctx.staging, f"{video_id}.mcap"), "wb") as f:
                f.write(slot.read_bytes(MCAP))
        return [f"wrote {len(ctx.videos)} MCAP files (<video_id>.mcap; open them in Foxglove)"]
