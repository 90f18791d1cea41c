"""mask ``provided``: the object masks a dataset ships (its ground truth's ``masks.parquet``, label 1), as they are."""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np

from pipeline.corpus import VideoItem
from workers.backends import BackendParams
from workers.datasets.gt_corpus import GroundTruth
from workers.formats import GT_OBJECT_LABEL, decode_labels, resize_nearest
from workers.tracks import Frames, HandTrack, MaskTrack


class Params(BackendParams):
    name: Literal["provided"] = "provided"
    side_inputs: ClassVar[tuple[str, ...]] = ("gt_uri",)


class Backend:
    def __init__(self, params: Params):
        self.params = params

    def segment(self, video: VideoItem, frames: Frames, hands: HandTrack) -> MaskTrack:
        truth = GroundTruth.of(video, f"mask backend {self.params.name!r}")
        masks = [
            resize_nearest(decode_labels(png), frames.width, frames.height) == GT_OBJECT_LABEL
            for png in truth.labels_at(frames.source_frame_index)
        ]
        return MaskTrack(list(masks), np.ones(len(masks)))
