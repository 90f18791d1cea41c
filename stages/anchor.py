"""anchor: the final object trajectory T_cam_obj(t): periodic re-anchoring, then smoothing.

Every ``every`` frames (K; 0 turns it off, the paper's "w/o anchor") the rotation from the
segment's first frame s to its last frame e is estimated directly with a wider window: ICP between
the two frames' clouds started from the chained estimate, weighted Procrustes between their joints,
fused by the ComPose network run on the window (s, (s + e) / 2, e). The difference from the chained
rotation is spread over the segment by SLERP (``workers.geometry.anchoring``). The network is the
compose stage's own checkpoint (from its ``compose.json``).

Then centred sliding windows without phase lag: quaternion averaging for rotation, moving average
for translation (``rotation_window`` / ``translation_window`` frames; 1 turns each off).

Outputs (``TRAJECTORY_SCHEMA``): ``trajectory.parquet`` (final), ``anchored.parquet`` (re-anchored,
not smoothed; compose's own output is the un-anchored one), ``world_trajectory.parquet``:
``T_world_obj = T_world_cam T_cam_obj`` with the world the first frame's camera, from the pointmap's
camera poses when it gives them (a camera without poses is taken as static, so this equals the
camera-frame trajectory); and ``anchor.json``: segments, correction angles, whether camera poses
were used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field

from pipeline.artifact import Artifact
from pipeline.stage import Resources, Stage, StageParams, VideoContext
from stages.compose import CHECKPOINT_KEY, INFO, NETWORK_INPUTS, TRAJECTORY, read_video_inputs
from stages.pointmap import POINTS
from workers.compose.object_cue import ObjectCueParams
from workers.devices import Device
from workers.formats import TRAJECTORY_SCHEMA, AnchorInfo, ComposeInfo, column_array, trajectory_table

FINAL = Artifact("anchor", "trajectory.parquet", TRAJECTORY_SCHEMA)
ANCHORED = Artifact("anchor", "anchored.parquet", TRAJECTORY_SCHEMA)
WORLD = Artifact("anchor", "world_trajectory.parquet", TRAJECTORY_SCHEMA)
ANCHOR_INFO = Artifact("anchor", "anchor.json", AnchorInfo)

if TYPE_CHECKING:
    from workers.compose.network import ComPoseNet


class AnchorParams(StageParams):
    every: int = Field(8, ge=0, description="re-anchor every K frames (0: off)")
    rotation_window: int = Field(5, ge=1, description="frames in the centred quaternion-averaging window (1: off)")
    translation_window: int = Field(5, ge=1, description="frames in the centred moving-average window (1: off)")
    object_cue: ObjectCueParams = ObjectCueParams()
    device: Device = Field("cpu", description="torch device of the anchor network pass")


class Anchor(Stage):
    name = "anchor"
    version = "1"
    inputs = (TRAJECTORY, INFO, *NETWORK_INPUTS)
    outputs = (FINAL, ANCHORED, WORLD, ANCHOR_INFO)
    Params = AnchorParams
    resources = Resources(num_cpus=1.0)
    params: AnchorParams

    def setup(self) -> None:
        self.models: dict[str, ComPoseNet] = {}

    def model_for(self, info: ComposeInfo) -> ComPoseNet:
        """The network compose ran (its checkpoint and weights digest), loaded once per worker."""
        from workers.compose.checkpoint import load_model
        from workers.devices import torch_device

        key = f"{info.checkpoint}|{info.weights_sha256}|{info.backbone_id}"
        if key not in self.models:
            self.models[key] = load_model(
                info.checkpoint, CHECKPOINT_KEY, torch_device(self.params.device), info.backbone_id
            )
        return self.models[key]

    def process(self, ctx: VideoContext) -> None:
        from workers.compose.inference import direct_rotations
        from workers.devices import torch_device
        from workers.geometry.anchoring import reanchor, segments
        from workers.geometry.rotations import matrix_to_quat, quat_to_matrix
        from workers.geometry.smoothing import moving_average, smooth_quaternions

        p = self.params
        table = ctx.inputs.read_table(TRAJECTORY)
        info = ctx.inputs.read_json(INFO, ComposeInfo)
        rotations = quat_to_matrix(column_array(table, "quat_xyzw", (4,)))
        translations = column_array(table, "t_xyz_m", (3,))
        frame_index, source_frame_index, timestamp_s = (
            table.column(n).to_numpy() for n in ("frame_index", "source_frame_index", "timestamp_s")
        )
        valid = table.column("valid").to_numpy(zero_copy_only=False)
        spans = segments(len(table), p.every)
        directs: list[np.ndarray] = []
        if spans:
            model = self.model_for(info)
            inputs = read_video_inputs(
                ctx.inputs, model.config.crop_size, info.crop_margin, p.object_cue.min_points, model.config.cloud_points
            )
            init = np.stack([rotations[e] @ rotations[s].T for s, e in spans])
            directs = list(direct_rotations(model, inputs, spans, init, p.object_cue, torch_device(p.device)))
        anchored, corrections = reanchor(rotations, [(s, e, d) for (s, e), d in zip(spans, directs)])
        q_anchored = matrix_to_quat(anchored)
        ctx.output.write_table(
            ANCHORED, trajectory_table(frame_index, source_frame_index, timestamp_s, q_anchored, translations, valid)
        )
        q_final = smooth_quaternions(q_anchored, p.rotation_window)
        t_final = moving_average(translations, p.translation_window)
        ctx.output.write_table(
            FINAL, trajectory_table(frame_index, source_frame_index, timestamp_s, q_final, t_final, valid)
        )

        points = ctx.inputs.read_table(POINTS, columns=["cam_quat_xyzw", "cam_t_xyz_m", "cam_pose_valid"])
        cam_valid = points.column("cam_pose_valid").to_numpy(zero_copy_only=False)
        moving = bool(cam_valid.all())
        r_world_cam = (
            quat_to_matrix(column_array(points, "cam_quat_xyzw", (4,)))
            if moving
            else np.tile(np.eye(3), (len(table), 1, 1))
        )
        t_world_cam = column_array(points, "cam_t_xyz_m", (3,)) if moving else np.zeros((len(table), 3))
        r_final = quat_to_matrix(q_final)
        world_r = r_world_cam @ r_final
        world_t = np.einsum("tij,tj->ti", r_world_cam, t_final) + t_world_cam
        ctx.output.write_table(
            WORLD,
            trajectory_table(frame_index, source_frame_index, timestamp_s, matrix_to_quat(world_r), world_t, valid),
        )
        ctx.output.write_json(
            ANCHOR_INFO,
            AnchorInfo(
                segments=[(int(s), int(e)) for s, e in spans],
                correction_deg=np.degrees(corrections).round(4).tolist(),
                camera_poses=moving,
            ),
        )
        ctx.frames = len(table)
