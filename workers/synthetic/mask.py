"""Synthetic masks: the ground-truth visible-object mask with segmentation-model-like errors.

Defaults, and what they stand for:
- ``boundary_px = 2``: per-frame erosion or dilation up to 2 px at 640-px frames, the order of the
  boundary error of SAM 2 / SAM 3 style video segmenters on DAVIS-like data (boundary F measured
  within a few pixels);
- ``flicker_probability = 0.05``: frames where the tracker's mask briefly swells or shrinks
  (a 3x larger boundary error), as seen in propagation drift;
- ``miss_probability = 0.03``: frames where the object is lost (no mask), as after heavy occlusion.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from pipeline.corpus import VideoItem
from pipeline.stage import StageParams
from pipeline.store import ArtifactDir
from workers.datasets.gt_corpus import decode_mask_png
from workers.synthetic.ground_truth import decoded_frames, gt_dir_for, read_gt_images, resize_nearest, video_rng

OBJECT_LABEL = 1


class SyntheticMaskParams(StageParams):
    name: Literal["synthetic"] = "synthetic"
    gt_root: str | None = Field(None, description="ground-truth folder (default: gt/ beside the corpus's videos/)")
    seed: int = 0
    boundary_px: int = Field(2, ge=0, description="largest per-frame erosion / dilation, pixels at a 640-px long side")
    flicker_probability: float = Field(0.05, ge=0, le=1)
    miss_probability: float = Field(0.03, ge=0, le=1)


def _morph(mask: np.ndarray, radius: int) -> np.ndarray:
    import cv2

    if radius == 0:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * abs(radius) + 1, 2 * abs(radius) + 1))
    op = cv2.dilate if radius > 0 else cv2.erode
    return op(mask.astype(np.uint8), kernel) > 0


class SyntheticMask:
    def __init__(self, params: SyntheticMaskParams):
        self.params = params

    def run(self, video: VideoItem, decoded: ArtifactDir) -> tuple[np.ndarray, list[np.ndarray | None], list[float]]:
        p = self.params
        gt_dir = gt_dir_for(video, p.gt_root, "stages.mask.backend.gt_root")
        frames = decoded_frames(decoded)
        rng = video_rng(p.seed, video.video_id, "mask")
        scale = max(frames.width, frames.height) / 640.0
        masks: list[np.ndarray | None] = []
        scores: list[float] = []
        for blob in read_gt_images(gt_dir, "masks.parquet", "mask_png", frames.source_frame_index):
            labels = resize_nearest(decode_mask_png(blob), frames.width, frames.height)
            mask = labels == OBJECT_LABEL
            if rng.uniform() < p.miss_probability:
                masks.append(None)
                scores.append(0.0)
                continue
            limit = p.boundary_px * (3 if rng.uniform() < p.flicker_probability else 1)
            radius = int(round(rng.uniform(-limit, limit) * scale))
            masks.append(_morph(mask, radius))
            scores.append(float(np.clip(0.95 - 0.1 * abs(radius) / max(1, limit), 0.0, 1.0)))
        return frames.frame_index, masks, scores
