"""compose: the ComPose object trajectory of each video (object ICP + weighted-Procrustes hand
rotation fused by the learned alpha; centroid translation plus the learned residual).

Outputs, one row per decoded frame or consecutive frame pair:
- ``trajectory.parquet`` (``TRAJECTORY_SCHEMA``): ``T_cam_obj`` per frame, rotations chained from
  ``R_0 = I`` (no object template: the object frame is the first frame's camera-aligned one);
- ``pairs.parquet`` (``PAIRS_SCHEMA``): per pair i -> i+1, R_obj, R_hand, alpha, the fused rotation
  and the 21 joint weights, from which the eval rebuilds the alpha = 0 / 1 / 0.5 variants;
- ``translation.parquet``: per frame the point-cloud centroid ``centroid_xyz_m``, the learned residual
  ``delta_xyz_m`` and whether the frame had object points (``observed``);
- ``compose.json``: the checkpoint used (directory and weights digest), so later stages that run
  the same network (anchor) use the same model.
The checkpoint is a local directory written by ``compose train`` or a hub id; the default is the
``cpu`` checkpoint shipped in ``workers/compose/checkpoints/cpu``.
"""

from __future__ import annotations

import hashlib
import os
from typing import Literal

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.stage import Resources, Stage, StageError, StageParams, VideoContext
from workers.compose.object_cue import ObjectCueParams
from workers.tables import NUM_JOINTS, PAIRS_SCHEMA, QUAT, TRAJECTORY_SCHEMA, VEC3, fixed_list, trajectory_table

TRANSLATION_SCHEMA = pa.schema([("frame_index", pa.int32()), ("centroid_xyz_m", VEC3), ("delta_xyz_m", VEC3), ("observed", pa.bool_())])
CHECKPOINT_KEY = "stages.compose.checkpoint"


class ComposeParams(StageParams):
    checkpoint: str | None = Field(None, description="checkpoint directory or hub id (default: the shipped cpu checkpoint)")
    backbone_id: str | None = Field(None, description="paper preset: DINOv2 weights (local directory or hub id) replacing the checkpoint's")
    window: int = Field(3, ge=2, description="frames per network window; windows slide by one frame")
    batch_size: int = Field(32, ge=1, description="windows per network call")
    crop_margin: float = Field(1.3, ge=1.0)
    device: Literal["cpu", "cuda", "auto"] = "auto"
    object_cue: ObjectCueParams = ObjectCueParams()


_HASHES: dict[tuple[str, int, int], str] = {}


def _file_digest(path: str) -> str:
    stat = os.stat(path)
    key = (path, stat.st_size, stat.st_mtime_ns)
    if key not in _HASHES:
        with open(path, "rb") as f:
            _HASHES[key] = hashlib.sha256(f.read()).hexdigest()
    return _HASHES[key]


class Compose(Stage):
    name = "compose"
    version = "2"
    inputs = ("decode", "mask", "pointmap", "hands")
    outputs = {"trajectory.parquet": TRAJECTORY_SCHEMA, "pairs.parquet": PAIRS_SCHEMA, "translation.parquet": TRANSLATION_SCHEMA,
               "compose.json": None}
    Params = ComposeParams
    resources = Resources(num_cpus=1.0)
    params: ComposeParams

    def checkpoint_name(self) -> str:
        from workers.compose.checkpoint import SHIPPED_CPU_CHECKPOINT

        return self.params.checkpoint or SHIPPED_CPU_CHECKPOINT

    def identity(self) -> dict:
        name = self.checkpoint_name()
        weights = os.path.join(name, "model.safetensors")
        return {"checkpoint": _file_digest(weights) if os.path.isfile(weights) else name}

    def setup(self) -> None:
        from workers.compose.checkpoint import CheckpointError, load_model, resolve_checkpoint
        from workers.devices import torch_device

        self.device = torch_device(self.params.device)
        try:
            self.checkpoint_dir = resolve_checkpoint(self.checkpoint_name(), CHECKPOINT_KEY)
            self.model = load_model(self.checkpoint_dir, CHECKPOINT_KEY, self.device, self.params.backbone_id)
        except CheckpointError as exc:
            raise StageError("no_checkpoint", str(exc)) from exc

    def process(self, ctx: VideoContext) -> None:
        from workers.compose.inference import predict_video
        from workers.compose.inputs import gather_inputs
        from workers.geometry.rotations import matrix_to_quat

        p = self.params
        inputs = gather_inputs(ctx.inputs["decode"], ctx.inputs["mask"], ctx.inputs["pointmap"], ctx.inputs["hands"],
                               self.model.config.crop_size, p.crop_margin, p.object_cue.min_points, self.model.config.cloud_points)
        if len(inputs) < 2:
            raise StageError("too_short", f"ComPose needs at least 2 decoded frames, this video has {len(inputs)}")
        if not inputs.obj_ok.any() and not inputs.hand_ok.any():
            raise StageError("no_cues", "no frame has object points or a detected hand: check the mask, pointmap and hands outputs")
        pred = predict_video(self.model, inputs, p.window, p.batch_size, p.object_cue, self.device)
        ctx.output.write_table("trajectory.parquet", trajectory_table(
            inputs.frame_index, inputs.source_frame_index, inputs.timestamp_s, matrix_to_quat(pred.rotations), pred.translations, pred.valid))
        ctx.output.write_table("pairs.parquet", pa.Table.from_arrays([
            pa.array(inputs.frame_index[:-1].astype(np.int32)), pa.array(inputs.frame_index[1:].astype(np.int32)),
            fixed_list(matrix_to_quat(pred.r_obj), QUAT), fixed_list(matrix_to_quat(pred.r_hand), QUAT),
            pa.array(pred.alpha, pa.float64()), fixed_list(matrix_to_quat(pred.r_fused), QUAT),
            pa.array(pred.obj_ok), fixed_list(pred.weights, pa.list_(pa.float64(), NUM_JOINTS)),
        ], schema=PAIRS_SCHEMA))
        ctx.output.write_table("translation.parquet", pa.Table.from_arrays([
            pa.array(inputs.frame_index.astype(np.int32)), fixed_list(np.nan_to_num(pred.centroid), VEC3),
            fixed_list(pred.delta, VEC3), pa.array(inputs.obj_ok),
        ], schema=TRANSLATION_SCHEMA))
        ctx.output.write_json("compose.json", {
            "checkpoint": self.checkpoint_dir, "weights_sha256": _file_digest(os.path.join(self.checkpoint_dir, "model.safetensors")),
            "backbone_id": p.backbone_id, "window": p.window, "crop_margin": p.crop_margin})
        ctx.frames = len(inputs)
