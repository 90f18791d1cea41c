"""What a mask backend is: the held object's mask per frame, from the frames and the hands stage's joints.

The hand is how every backend finds *the* object among the things in view (the paper keeps the
candidate nearest the hand); it comes from the hands stage, so hands are estimated once, by the
configured estimator, and are part of the mask's cache key.
"""

from __future__ import annotations

from typing import Protocol

from pipeline.corpus import VideoItem
from workers.tracks import Frames, HandTrack, MaskTrack


class MaskBackend(Protocol):
    def segment(self, video: VideoItem, frames: Frames, hands: HandTrack) -> MaskTrack:
        """Per frame the object's (H, W) bool mask at the decoded size, or None where it is not seen."""
        ...
