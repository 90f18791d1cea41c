"""pointmap ``rgbd``: the capture's depth (the manifest's ``depth_uri``, ``workers.backends.captured_depth``)
back-projected under the mask. Exact and metric where depth exists; no camera motion is estimated
(poses marked invalid).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np

from pipeline.corpus import VideoItem
from workers.backends import BackendParams
from workers.backends.captured_depth import captured_depths
from workers.geometry.camera import backproject
from workers.tracks import Frames, MaskTrack, PointTrack


class Params(BackendParams):
    name: Literal["rgbd"] = "rgbd"


class Backend:
    def __init__(self, params: BackendParams):
        self.params = params

    def depths(self, video: VideoItem, frames: Frames) -> Iterable[np.ndarray]:
        """Per decoded frame (H, W) depth in metres at the decoded size (0: none)."""
        return captured_depths(video, frames, "stages.pointmap.backend")

    def reconstruct(self, video: VideoItem, frames: Frames, masks: MaskTrack) -> PointTrack:
        points, confidence = [], []
        for depth, mask in zip(self.depths(video, frames), masks.masks):
            points.append(np.zeros((0, 3)) if mask is None else backproject(depth, mask, frames.intrinsics))
            confidence.append(0.0 if mask is None else 1.0)
        return PointTrack.from_clouds(points, confidence)
