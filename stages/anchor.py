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

import numpy as np
from pydantic import Field

from pipeline.stage import Resources, Stage, StageParams, VideoContext
from workers.compose.object_cue import ObjectCueParams
from workers.tables import TRAJECTORY_SCHEMA, column_array, trajectory_table


class AnchorParams(StageParams):
    every: int = Field(8, ge=0, description="re-anchor every K frames (0: off)")
    rotation_window: int = Field(5, ge=1, description="frames in the centred quaternion-averaging window (1: off)")
    translation_window: int = Field(5, ge=1, description="frames in the centred moving-average window (1: off)")
    object_cue: ObjectCueParams = ObjectCueParams()
    device: str = Field("cpu", description="torch device of the anchor network pass")


class Anchor(Stage):
    name = "anchor"
    version = "1"
    inputs = ("compose", "decode", "mask", "pointmap", "hands")
    outputs = {"trajectory.parquet": TRAJECTORY_SCHEMA, "anchored.parquet": TRAJECTORY_SCHEMA,
               "world_trajectory.parquet": TRAJECTORY_SCHEMA, "anchor.json": None}
    Params = AnchorParams
    resources = Resources(num_cpus=1.0)
    params: AnchorParams

    def setup(self) -> None:
        self.models: dict[str, object] = {}

    def model_for(self, info: dict):
        from workers.compose.checkpoint import load_model

        key = f"{info['checkpoint']}|{info['weights_sha256']}|{info.get('backbone_id')}"
        if key not in self.models:
            self.models[key] = load_model(info["checkpoint"], "stages.compose.checkpoint", self.params.device, info.get("backbone_id"))
        return self.models[key]

    def direct_rotations(self, ctx: VideoContext, info: dict, chained: np.ndarray, spans: list[tuple[int, int]]) -> list[np.ndarray]:
        import torch

        from workers.compose.fusion import fuse_cues, hand_rotations
        from workers.compose.inference import window_tensors
        from workers.compose.inputs import gather_inputs
        from workers.compose.object_cue import object_rotations

        model = self.model_for(info)
        inputs = gather_inputs(ctx.inputs["decode"], ctx.inputs["mask"], ctx.inputs["pointmap"], ctx.inputs["hands"],
                               model.config.crop_size, info.get("crop_margin", 1.3), self.params.object_cue.min_points,
                               model.config.cloud_points)
        frames = np.array([[s, (s + e) // 2, e] for s, e in spans])
        init = np.stack([chained[e] @ chained[s].T for s, e in spans])
        r_obj, obj_ok = object_rotations(inputs.points, spans, self.params.object_cue, init=init)
        with torch.no_grad():
            weights, alpha, _ = model(**window_tensors(inputs, frames, self.params.device), pairs=[(0, 2)])
        joints = torch.from_numpy(inputs.joints_cam[frames])
        r_hand = hand_rotations(joints, weights[:, :, :].double().cpu(), [(0, 2)])[:, 0].numpy()
        hand_ok = inputs.hand_ok[frames[:, 0]] & inputs.hand_ok[frames[:, 2]]
        fused, _, _ = fuse_cues(r_obj, obj_ok, r_hand, hand_ok, alpha[:, 0].double().cpu().numpy(), init)
        return list(fused)

    def process(self, ctx: VideoContext) -> None:
        from workers.geometry.anchoring import reanchor, segments
        from workers.geometry.rotations import matrix_to_quat, quat_to_matrix
        from workers.geometry.smoothing import moving_average, smooth_quaternions

        p = self.params
        compose = ctx.inputs["compose"]
        table = compose.read_table("trajectory.parquet")
        info = compose.read_json("compose.json")
        rotations = quat_to_matrix(column_array(table, "quat_xyzw", (4,)))
        translations = column_array(table, "t_xyz_m", (3,))
        columns = [table.column(n).to_numpy() for n in ("frame_index", "source_frame_index", "timestamp_s")]
        valid = table.column("valid").to_numpy(zero_copy_only=False)
        spans = segments(len(table), p.every)
        directs = self.direct_rotations(ctx, info, rotations, spans) if spans else []
        anchored, corrections = reanchor(rotations, [(s, e, d) for (s, e), d in zip(spans, directs)])
        q_anchored = matrix_to_quat(anchored)
        ctx.output.write_table("anchored.parquet", trajectory_table(*columns, q_anchored, translations, valid))
        q_final = smooth_quaternions(q_anchored, p.rotation_window)
        t_final = moving_average(translations, p.translation_window)
        ctx.output.write_table("trajectory.parquet", trajectory_table(*columns, q_final, t_final, valid))

        points = ctx.inputs["pointmap"].read_table("points.parquet", columns=["cam_quat_xyzw", "cam_t_xyz_m", "cam_pose_valid"])
        cam_valid = points.column("cam_pose_valid").to_numpy(zero_copy_only=False)
        moving = bool(cam_valid.all())
        r_world_cam = quat_to_matrix(column_array(points, "cam_quat_xyzw", (4,))) if moving else np.tile(np.eye(3), (len(table), 1, 1))
        t_world_cam = column_array(points, "cam_t_xyz_m", (3,)) if moving else np.zeros((len(table), 3))
        r_final = quat_to_matrix(q_final)
        world_r = r_world_cam @ r_final
        world_t = np.einsum("tij,tj->ti", r_world_cam, t_final) + t_world_cam
        ctx.output.write_table("world_trajectory.parquet", trajectory_table(*columns, matrix_to_quat(world_r), world_t, valid))
        ctx.output.write_json("anchor.json", {
            "segments": [list(s) for s in spans], "correction_deg": np.degrees(corrections).round(4).tolist(),
            "camera_poses": moving})
        ctx.frames = len(table)
