"""pointmap ``rgbd``: the capture's depth (the manifest's ``depth_uri``) back-projected under the mask.

``depth_uri`` names a ``depth.parquet`` of 16-bit PNGs with their metric scale (``GT_DEPTH_SCHEMA``,
as ``compose import`` writes it), indexed by source frame. Exact and metric where depth exists; no
camera motion is estimated (poses marked invalid).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np

from pipeline.corpus import VideoItem
from pipeline.stage import StageError
from workers.backends import BackendParams
from workers.datasets.gt_corpus import read_depth_table
from workers.formats import decode_depth, resize_nearest
from workers.geometry.camera import backproject
from workers.tracks import Frames, MaskTrack, PointTrack


class Params(BackendParams):
    name: Literal["rgbd"] = "rgbd"


class Backend:
    def __init__(self, params: BackendParams):
        self.params = params

    def depth_pngs(self, video: VideoItem, frames: Frames) -> tuple[list[bytes], float]:
        """Per decoded frame the depth PNG, and the depth unit in metres."""
        if video.depth_uri is None:
            raise StageError(
                "no_depth",
                f"the rgbd backend needs depth for {video.video_id!r}: give the manifest a 'depth_uri' "
                "column pointing to its depth.parquet, or choose another stages.pointmap.backend",
            )
        try:
            return read_depth_table(video.depth_uri, frames.source_frame_index)
        except FileNotFoundError:
            raise StageError(
                "no_depth",
                f"the depth file {video.depth_uri!r} of {video.video_id!r} does not exist; fix the "
                "manifest's depth_uri or choose another stages.pointmap.backend",
            ) from None

    def depths(self, video: VideoItem, frames: Frames) -> Iterable[np.ndarray]:
        """Per decoded frame (H, W) depth in metres at the decoded size (0: none)."""
        pngs, scale = self.depth_pngs(video, frames)
        return (resize_nearest(decode_depth(png, scale), frames.width, frames.height) for png in pngs)

    def reconstruct(self, video: VideoItem, frames: Frames, masks: MaskTrack) -> PointTrack:
        points, confidence = [], []
        for depth, mask in zip(self.depths(video, frames), masks.masks):
            points.append(np.zeros((0, 3)) if mask is None else backproject(depth, mask, frames.intrinsics))
            confidence.append(0.0 if mask is None else 1.0)
        return PointTrack.from_clouds(points, confidence)
