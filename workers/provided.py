"""``provided`` and ``rgbd`` backends: annotations and depth that come with a dataset, used as they are.

- mask ``provided``: the dataset's object masks (``gt/<video_id>/masks.parquet``, label 1);
- hands ``provided``: the dataset's 21 joints (``gt/<video_id>/hand_joints.parquet``);
- pointmap ``rgbd``: the capture's depth (the manifest's ``depth_uri``, a ``depth.parquet`` of
  16-bit PNGs with their metric scale, as ``compose import`` writes it) back-projected with the
  video's intrinsics under the mask stage's masks: real and exact where depth exists.

They read the same tables as the ``synthetic`` backends, without the added estimator noise.
"""

from __future__ import annotations

import os
from typing import Literal

import numpy as np
from pydantic import Field

from pipeline.corpus import VideoItem
from pipeline.stage import StageError, StageParams
from workers.synthetic.hands import SyntheticHands, SyntheticHandsParams
from workers.synthetic.mask import SyntheticMask, SyntheticMaskParams
from workers.synthetic.pointmap import SyntheticPointmap, SyntheticPointmapParams


class ProvidedMaskParams(StageParams):
    name: Literal["provided"] = "provided"
    gt_root: str | None = Field(None, description="annotation folder (default: gt/ beside the corpus's videos/)")


class ProvidedHandsParams(StageParams):
    name: Literal["provided"] = "provided"
    gt_root: str | None = Field(None, description="annotation folder (default: gt/ beside the corpus's videos/)")


class RGBDPointmapParams(StageParams):
    name: Literal["rgbd"] = "rgbd"


class ProvidedMask(SyntheticMask):
    def __init__(self, params: ProvidedMaskParams):
        super().__init__(SyntheticMaskParams(gt_root=params.gt_root, boundary_px=0, flicker_probability=0.0,
                                             miss_probability=0.0))


class ProvidedHands(SyntheticHands):
    def __init__(self, params: ProvidedHandsParams):
        super().__init__(SyntheticHandsParams(gt_root=params.gt_root, joint_noise_m=0.0, articulation_bias_m=0.0,
                                              root_noise_m=0.0, pixel_noise=0.0, drop_probability=0.0))


class RGBDPointmap(SyntheticPointmap):
    """Exact back-projection of captured depth; no camera motion is estimated (poses marked invalid)."""

    def __init__(self, params: RGBDPointmapParams):
        super().__init__(SyntheticPointmapParams(depth_noise=0.0, scale_range=(1.0, 1.0), hole_fraction=0.0))

    def depth_file(self, video: VideoItem) -> str:
        if video.depth_uri is None or not os.path.isfile(video.depth_uri):
            raise StageError(
                "no_depth",
                f"the rgbd backend needs depth for {video.video_id!r}: give the manifest a 'depth_uri' column pointing "
                f"to its depth.parquet (got {video.depth_uri!r}), or choose another stages.pointmap.backend",
            )
        return video.depth_uri

    def camera_poses(self, gt_dir, frames, count: int, scale: float):
        return np.tile([0.0, 0.0, 0.0, 1.0], (count, 1)), np.zeros((count, 3)), np.zeros(count, bool)
