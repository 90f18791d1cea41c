"""What a hands backend is: 21 joints per frame, in pixels and camera metres, from the decoded frames."""

from __future__ import annotations

from typing import Protocol

from pipeline.corpus import VideoItem
from workers.tracks import Frames, HandTrack


class HandsBackend(Protocol):
    def estimate(self, video: VideoItem, frames: Frames) -> HandTrack:
        """The hand in every frame (MediaPipe / OpenPose joint order); frames without one are marked, never invented."""
        ...
