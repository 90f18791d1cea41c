"""mask ``synthetic``: the ground-truth masks (``provided``) with segmentation-model-like errors.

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
from workers.backends.mask import provided
from workers.seeding import video_rng
from workers.tracks import Frames, HandTrack, MaskTrack


class Params(provided.Params):
    name: Literal["synthetic"] = "synthetic"  # type: ignore[assignment]
    seed: int = Field(0, description="seed of the simulated errors (with the video id)")
    boundary_px: int = Field(2, ge=0, description="largest per-frame erosion / dilation, pixels at a 640-px long side")
    flicker_probability: float = Field(
        0.05, ge=0, le=1, description="share of frames whose boundary error is 3x larger"
    )
    miss_probability: float = Field(0.03, ge=0, le=1, description="share of frames with no mask")


def _morph(mask: np.ndarray, radius: int) -> np.ndarray:
    import cv2

    if radius == 0:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * abs(radius) + 1, 2 * abs(radius) + 1))
    op = cv2.dilate if radius > 0 else cv2.erode
    return op(mask.astype(np.uint8), kernel) > 0


class Backend(provided.Backend):
    params: Params

    def segment(self, video: VideoItem, frames: Frames, hands: HandTrack) -> MaskTrack:
        p = self.params
        exact = super().segment(video, frames, hands)
        rng = video_rng(p.seed, video.video_id, "mask")
        scale = max(frames.width, frames.height) / 640.0
        masks: list[np.ndarray | None] = []
        scores: list[float] = []
        for mask in exact.masks:
            if rng.uniform() < p.miss_probability:
                masks.append(None)
                scores.append(0.0)
                continue
            limit = p.boundary_px * (3 if rng.uniform() < p.flicker_probability else 1)
            radius = int(round(rng.uniform(-limit, limit) * scale))
            masks.append(_morph(mask, radius))  # type: ignore[arg-type]
            scores.append(float(np.clip(0.95 - 0.1 * abs(radius) / max(1, limit), 0.0, 1.0)))
        return MaskTrack(masks, np.array(scores))
