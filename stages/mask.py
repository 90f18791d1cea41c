"""mask: per-frame mask of the manipulated object, found at the hand.

Output ``masks.parquet`` (``MASKS_SCHEMA``), one row per decoded frame: ``mask_png`` (8-bit PNG,
255 = object, at the decoded frame size; empty bytes when there is no mask), ``area_px``,
``bbox_xyxy`` (pixels, inclusive-exclusive; zeros without a mask) and ``score``. As in the paper,
masks under ``min_area_px`` pixels are dropped as noise. Backends (``workers.backends.mask``) see the
frames and the hands stage's joints: the hand is how they tell the held object from the rest.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from pydantic import Field, SerializeAsAny

from pipeline.artifact import Artifact
from pipeline.stage import Inputs, Resources, VideoContext
from stages.backend_stage import BackendStage, BackendStageParams
from stages.decode import FRAMES, VIDEO, read_frames
from stages.hands import HANDS, read_hands
from workers.backends import BackendParams
from workers.backends.mask import MASK_BACKENDS
from workers.formats import MASKS_SCHEMA, decode_mask, encode_mask
from workers.tracks import MaskTrack

MASKS = Artifact("mask", "masks.parquet", MASKS_SCHEMA)


class MaskParams(BackendStageParams):
    registry = MASK_BACKENDS
    backend: SerializeAsAny[BackendParams] = Field(
        default_factory=MASK_BACKENDS.default_params,
        description=f"which estimator (its name: {', '.join(MASK_BACKENDS.names())}), and its settings",
    )
    min_area_px: int = Field(100, ge=0, description="masks with fewer pixels are dropped as noise")


def kept(track: MaskTrack, min_area_px: int) -> MaskTrack:
    """The track without masks under ``min_area_px`` pixels (at least one): those frames get no mask and score 0."""
    masks: list[np.ndarray | None] = []
    scores = []
    for mask, score in zip(track.masks, track.scores):
        big = mask is not None and int(mask.sum()) >= max(1, min_area_px)
        masks.append(mask if big else None)
        scores.append(float(score) if big else 0.0)
    return MaskTrack(masks, np.array(scores))


def masks_table(frame_index: np.ndarray, track: MaskTrack) -> pa.Table:
    boxes = track.boxes()
    return pa.Table.from_pydict(
        {
            "frame_index": pa.array(np.asarray(frame_index), pa.int32()),
            "mask_png": [b"" if m is None else encode_mask(m) for m in track.masks],
            "area_px": pa.array([0 if m is None else int(m.sum()) for m in track.masks], pa.int32()),
            "bbox_xyxy": pa.array(boxes.tolist(), pa.list_(pa.int32(), 4)),
            "score": pa.array(np.asarray(track.scores), pa.float32()),
        },
        schema=MASKS_SCHEMA,
    )


def read_masks(inputs: Inputs) -> MaskTrack:
    table = inputs.read_table(MASKS, columns=["mask_png", "score"])
    return MaskTrack(
        [decode_mask(png) for png in table.column("mask_png").to_pylist()],
        table.column("score").to_numpy().astype(np.float64),
    )


class Mask(BackendStage):
    name = "mask"
    version = "1"
    inputs = (FRAMES, VIDEO, HANDS)
    outputs = (MASKS,)
    Params = MaskParams
    resources = Resources(num_cpus=1.0)
    registry = MASK_BACKENDS
    params: MaskParams

    def process(self, ctx: VideoContext) -> None:
        frames = read_frames(ctx.inputs)
        track = self.backend.segment(ctx.video, frames, read_hands(ctx.inputs))
        ctx.output.write_table(MASKS, masks_table(frames.frame_index, kept(track, self.params.min_area_px)))
        ctx.frames = len(frames)
