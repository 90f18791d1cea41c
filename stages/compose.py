"""compose: the ComPose object trajectory of each video (the object cue, optical flow lifted by the point map
or ICP, and the weighted-Procrustes hand rotation fused by the learned alpha; centroid translation plus the
learned residual).

Outputs, one row per decoded frame or consecutive frame pair:
- ``trajectory.parquet`` (``TRAJECTORY_SCHEMA``): ``T_cam_obj`` per frame, rotations chained from
  ``R_0 = I`` (no object template: the object frame is the first frame's camera-aligned one);
- ``pairs.parquet`` (``PAIRS_SCHEMA``): per pair i -> i+1, R_obj (and whether flow gave it), R_hand, alpha,
  the fused rotation, the 21 joint weights and the rolling cue (where the object rolls on the support plane,
  the fused rotation's turn about the rolling axis is the one its travel gives), from which the eval rebuilds
  the alpha = 0 / 1 / 0.5 variants;
- ``translation.parquet`` (``TRANSLATION_SCHEMA``): per frame the point-cloud centroid, the learned
  residual and whether the frame had object points;
- ``compose.json`` (``ComposeInfo``): the checkpoint used (directory and weights digest), so later
  stages that run the same network (anchor) use the same model.
The checkpoint is a local directory written by ``compose train`` or a hub id; the default is the
``cpu`` checkpoint shipped in ``workers/compose/checkpoints/cpu``.
"""

from __future__ import annotations

import hashlib
import logging
import os
from typing import Any

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.artifact import Artifact
from pipeline.stage import Inputs, Resources, Stage, StageError, StageParams, VideoContext
from stages.decode import FRAMES, VIDEO, read_frames
from stages.hands import HANDS, read_hands
from stages.mask import MASKS, read_masks
from stages.pointmap import POINTS, read_points
from workers.compose import SHIPPED_CPU_CHECKPOINT
from workers.compose.inputs import VideoInputs, build_inputs
from workers.compose.object_cue import ObjectCueParams
from workers.devices import Device
from workers.formats import (
    PAIRS_SCHEMA,
    QUAT,
    TRAJECTORY_SCHEMA,
    TRANSLATION_SCHEMA,
    VEC3,
    ComposeInfo,
    fixed_list,
    trajectory_table,
)
from workers.geometry.hand import NUM_JOINTS
from workers.geometry.rolling import RollingParams

TRAJECTORY = Artifact("compose", "trajectory.parquet", TRAJECTORY_SCHEMA)
PAIRS = Artifact("compose", "pairs.parquet", PAIRS_SCHEMA)
TRANSLATION = Artifact("compose", "translation.parquet", TRANSLATION_SCHEMA)
INFO = Artifact("compose", "compose.json", ComposeInfo)
NETWORK_INPUTS = (FRAMES, VIDEO, MASKS, POINTS, HANDS)
CHECKPOINT_KEY = "stages.compose.checkpoint"


class ComposeParams(StageParams):
    checkpoint: str | None = Field(
        None, description="checkpoint directory or hub id (default: the shipped cpu checkpoint)"
    )
    backbone_id: str | None = Field(
        None, description="paper preset: DINOv2 weights (local directory or hub id) replacing the checkpoint's"
    )
    window: int = Field(3, ge=2, description="frames per network window; windows slide by one frame")
    batch_size: int = Field(32, ge=1, description="windows per network call")
    crop_margin: float = Field(
        1.3, ge=1.0, description="image crops span the mask and hand box times this factor (context around them)"
    )
    device: Device = Field("auto", description="torch device of the network: auto (CUDA when present), cpu or cuda")
    residual: bool = Field(
        False,
        description="add the network's translation residual to the centroid (it made ATE worse than the centroid on "
        "the selection corpus; translation.parquet keeps it either way)",
    )
    object_cue: ObjectCueParams = ObjectCueParams()
    rolling: RollingParams = RollingParams()


_HASHES: dict[tuple[str, int, int], str] = {}


def file_digest(path: str) -> str:
    """SHA-256 of a file, computed once per process for each (path, size, mtime)."""
    stat = os.stat(path)
    key = (path, stat.st_size, stat.st_mtime_ns)
    if key not in _HASHES:
        with open(path, "rb") as f:
            _HASHES[key] = hashlib.sha256(f.read()).hexdigest()
    return _HASHES[key]


def read_video_inputs(
    inputs: Inputs, crop_size: int, margin: float = 1.3, min_object_points: int = 30, cloud_points: int = 128
) -> VideoInputs:
    """The network's inputs for one video, from a reader of ``NETWORK_INPUTS``."""
    return build_inputs(
        read_frames(inputs),
        read_masks(inputs),
        read_points(inputs),
        read_hands(inputs),
        crop_size,
        margin,
        min_object_points,
        cloud_points,
    )


class Compose(Stage):
    name = "compose"
    version = "6"
    inputs = NETWORK_INPUTS
    outputs = (TRAJECTORY, PAIRS, TRANSLATION, INFO)
    Params = ComposeParams
    resources = Resources(num_cpus=1.0)
    params: ComposeParams

    def checkpoint_name(self) -> str:
        return self.params.checkpoint or SHIPPED_CPU_CHECKPOINT

    def identity(self) -> dict[str, Any]:
        name = self.checkpoint_name()
        weights = os.path.join(name, "model.safetensors")
        return {"checkpoint": file_digest(weights) if os.path.isfile(weights) else name}

    def setup(self) -> None:
        from workers.compose.checkpoint import (
            CheckpointError,
            load_model,
            resolve_checkpoint,
            trained_object_cue,
            trained_with_filled_turns,
        )
        from workers.devices import torch_device

        self.device = torch_device(self.params.device)
        try:
            self.checkpoint_dir = resolve_checkpoint(self.checkpoint_name(), CHECKPOINT_KEY)
            self.model = load_model(self.checkpoint_dir, CHECKPOINT_KEY, self.device, self.params.backbone_id)
        except CheckpointError as exc:
            raise StageError("no_checkpoint", str(exc)) from exc
        self.fill_blind_turns = trained_with_filled_turns(self.checkpoint_dir)  # the cue the network learnt on
        trained = trained_object_cue(self.checkpoint_dir)
        if trained != self.params.object_cue.method:
            logging.getLogger(__name__).warning(
                "compose: the checkpoint %s was trained on the %s object cue but object_cue.method is %s: its alpha "
                "was learnt on the other cue's errors (set object_cue.method: %s to match it)",
                self.checkpoint_dir,
                trained,
                self.params.object_cue.method,
                trained,
            )

    def process(self, ctx: VideoContext) -> None:
        from workers.compose.inference import predict_video
        from workers.geometry.rotations import matrix_to_quat

        p = self.params
        inputs = read_video_inputs(
            ctx.inputs,
            self.model.config.crop_size,
            p.crop_margin,
            p.object_cue.min_points,
            self.model.config.cloud_points,
        )
        if len(inputs) < 2:
            raise StageError("too_short", f"ComPose needs at least 2 decoded frames, this video has {len(inputs)}")
        if not inputs.obj_ok.any() and not inputs.hand_ok.any():
            raise StageError(
                "no_cues", "no frame has object points or a detected hand: check the mask, pointmap and hands outputs"
            )
        pred = predict_video(
            self.model,
            inputs,
            p.window,
            p.batch_size,
            p.object_cue,
            self.device,
            p.residual,
            self.fill_blind_turns,
            p.rolling,
        )
        ctx.output.write_table(
            TRAJECTORY,
            trajectory_table(
                inputs.frame_index,
                inputs.source_frame_index,
                inputs.timestamp_s,
                matrix_to_quat(pred.rotations),
                pred.translations,
                pred.valid,
            ),
        )
        ctx.output.write_table(
            PAIRS,
            pa.Table.from_arrays(
                [
                    pa.array(inputs.frame_index[:-1].astype(np.int32)),
                    pa.array(inputs.frame_index[1:].astype(np.int32)),
                    fixed_list(matrix_to_quat(pred.r_obj), QUAT),
                    fixed_list(matrix_to_quat(pred.r_obj_filled), QUAT),
                    fixed_list(matrix_to_quat(pred.r_hand), QUAT),
                    pa.array(pred.alpha, pa.float64()),
                    fixed_list(matrix_to_quat(pred.r_fused), QUAT),
                    pa.array(pred.obj_ok),
                    pa.array(pred.obj_from_flow),
                    pa.array(pred.hand_ok),
                    fixed_list(pred.weights, pa.list_(pa.float64(), NUM_JOINTS)),
                    pa.array(pred.rolls.rolling),
                    fixed_list(pred.rolls.axes, VEC3),
                    fixed_list(matrix_to_quat(pred.rolls.rotations), QUAT),
                ],
                schema=PAIRS_SCHEMA,
            ),
        )
        ctx.output.write_table(
            TRANSLATION,
            pa.Table.from_arrays(
                [
                    pa.array(inputs.frame_index.astype(np.int32)),
                    fixed_list(np.nan_to_num(pred.centroid), VEC3),
                    fixed_list(pred.delta, VEC3),
                    pa.array(inputs.obj_ok),
                ],
                schema=TRANSLATION_SCHEMA,
            ),
        )
        ctx.output.write_json(
            INFO,
            ComposeInfo(
                checkpoint=self.checkpoint_dir,
                weights_sha256=file_digest(os.path.join(self.checkpoint_dir, "model.safetensors")),
                backbone_id=p.backbone_id,
                window=p.window,
                crop_margin=p.crop_margin,
                fill_blind_turns=self.fill_blind_turns,
                rolling=p.rolling,
            ),
        )
        ctx.frames = len(inputs)
