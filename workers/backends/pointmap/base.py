"""What a point-map backend is: the object's 3D points per frame, from the frames, the object masks and the
hand (which, like the object, moves: a backend that estimates the camera's motion leaves both out)."""

from __future__ import annotations

from typing import Protocol

from pipeline.corpus import VideoItem
from workers.tracks import Frames, HandTrack, MaskTrack, PointTrack


class PointmapBackend(Protocol):
    def reconstruct(self, video: VideoItem, frames: Frames, masks: MaskTrack, hands: HandTrack) -> PointTrack:
        """Per frame the points under the mask (camera frame, metres up to the backend's scale), their
        confidence, and the camera's pose relative to the first frame where the backend estimates it."""
        ...
