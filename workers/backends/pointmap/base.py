"""What a point-map backend is: the object's 3D points per frame, from the frames and the object masks."""

from __future__ import annotations

from typing import Protocol

from pipeline.corpus import VideoItem
from workers.tracks import Frames, MaskTrack, PointTrack


class PointmapBackend(Protocol):
    def reconstruct(self, video: VideoItem, frames: Frames, masks: MaskTrack) -> PointTrack:
        """Per frame the points under the mask (camera frame, metres up to the backend's scale), their
        confidence, and the camera's pose relative to the first frame where the backend estimates it."""
        ...
