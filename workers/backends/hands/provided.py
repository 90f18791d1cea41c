"""hands ``provided``: the 21 joints a dataset ships (its ground truth, ``hand_joints.parquet``), used as they are."""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np

from pipeline.corpus import VideoItem
from workers.backends import BackendParams
from workers.datasets.gt_corpus import GroundTruth
from workers.geometry.camera import project
from workers.tracks import Frames, HandTrack


class Params(BackendParams):
    name: Literal["provided"] = "provided"
    side_inputs: ClassVar[tuple[str, ...]] = ("gt_uri",)


class Backend:
    score = 1.0

    def __init__(self, params: Params):
        self.params = params

    def estimate(self, video: VideoItem, frames: Frames) -> HandTrack:
        joints, valid, handedness = GroundTruth.of(video, f"hands backend {self.params.name!r}").hands_at(
            frames.source_frame_index
        )
        joints = np.where(valid[:, None, None], joints, np.nan)
        return HandTrack(
            detected=valid,
            joints_px=project(joints, frames.intrinsics),
            joints_cam=joints,
            handedness=[handedness] * len(valid),
            score=np.where(valid, self.score, 0.0),
        )
