"""mask: per-frame mask of the manipulated object.

Output ``masks.parquet``, one row per decoded frame: ``frame_index``, ``mask_png`` (8-bit PNG,
255 = object, at the decoded frame size; empty bytes when there is no mask), ``area_px``,
``bbox_xyxy`` (pixels, inclusive-exclusive; zeros without a mask) and ``score``. As in the paper,
masks under ``min_area_px`` pixels are dropped as noise.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.stage import Resources, StageParams, VideoContext
from stages.backend_stage import BackendStage
from workers.classical_mask import ClassicalMaskParams
from workers.provided import ProvidedMaskParams
from workers.sam_masks import Sam2MaskParams, Sam3MaskParams
from workers.synthetic.mask import SyntheticMaskParams

MASKS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("mask_png", pa.binary()),
        ("area_px", pa.int32()),
        ("bbox_xyxy", pa.list_(pa.int32(), 4)),
        ("score", pa.float32()),
    ]
)


class MaskParams(StageParams):
    backend: Annotated[SyntheticMaskParams | ProvidedMaskParams | ClassicalMaskParams | Sam3MaskParams | Sam2MaskParams,
                       Field(discriminator="name")] = Field(
        default_factory=ClassicalMaskParams, description="which estimator (its ``name``), and its settings")
    min_area_px: int = Field(100, ge=0, description="masks with fewer pixels are dropped as noise")


def encode_mask(mask: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", np.where(mask, 255, 0).astype(np.uint8))
    return buf.tobytes()


def decode_mask(data: bytes) -> np.ndarray | None:
    """(H, W) bool mask, or None for a frame without one."""
    import cv2

    if not data:
        return None
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) > 127


def masks_table(frame_index: np.ndarray, masks: list[np.ndarray | None], scores: list[float], min_area_px: int) -> pa.Table:
    pngs, areas, boxes, kept_scores = [], [], [], []
    for mask, score in zip(masks, scores):
        area = int(mask.sum()) if mask is not None else 0
        if mask is None or area < max(1, min_area_px):
            pngs.append(b"")
            areas.append(0)
            boxes.append([0, 0, 0, 0])
            kept_scores.append(0.0)
            continue
        ys, xs = np.nonzero(mask)
        pngs.append(encode_mask(mask))
        areas.append(area)
        boxes.append([int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1])
        kept_scores.append(float(score))
    return pa.Table.from_pydict(
        {"frame_index": pa.array(frame_index, pa.int32()), "mask_png": pngs, "area_px": pa.array(areas, pa.int32()),
         "bbox_xyxy": pa.array(boxes, pa.list_(pa.int32(), 4)), "score": pa.array(kept_scores, pa.float32())},
        schema=MASKS_SCHEMA,
    )


class Mask(BackendStage):
    name = "mask"
    version = "1"
    inputs = ("decode",)
    outputs = {"masks.parquet": MASKS_SCHEMA}
    Params = MaskParams
    resources = Resources(num_cpus=1.0)
    backends = {"synthetic": "workers.synthetic.mask:SyntheticMask", "provided": "workers.provided:ProvidedMask",
                "classical": "workers.classical_mask:ClassicalMask", "sam3": "workers.sam_masks:Sam3Mask",
                "sam2": "workers.sam_masks:Sam2Mask"}
    params: MaskParams

    def process(self, ctx: VideoContext) -> None:
        frame_index, masks, scores = self.backend.run(ctx.video, ctx.inputs["decode"])
        ctx.output.write_table("masks.parquet", masks_table(frame_index, masks, scores, self.params.min_area_px))
        ctx.frames = len(frame_index)
