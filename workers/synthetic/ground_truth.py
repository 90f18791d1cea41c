"""Finding and reading a video's ground truth, resampled to the frames decode kept."""

from __future__ import annotations

import os
import zlib
from dataclasses import dataclass

import numpy as np
import pyarrow.parquet as pq

from pipeline.corpus import VideoItem
from pipeline.stage import StageError
from pipeline.store import ArtifactDir


def gt_dir_for(video: VideoItem, gt_root: str | None, config_key: str) -> str:
    """``<gt_root>/<video_id>``; by default the ``gt/`` folder beside the corpus's ``videos/`` folder."""
    root = gt_root or os.path.join(os.path.dirname(os.path.dirname(video.uri)), "gt")
    folder = os.path.join(root, video.video_id)
    if not os.path.isfile(os.path.join(folder, "object_pose.parquet")):
        raise StageError(
            "no_ground_truth",
            f"the synthetic backend needs ground truth at {folder!r}, which does not exist; generate the corpus "
            f"with `compose synth` or set {config_key}",
        )
    return folder


def video_rng(seed: int, video_id: str, salt: str) -> np.random.Generator:
    """A generator that depends only on the seed, the video and the backend."""
    return np.random.default_rng([seed, zlib.crc32(video_id.encode()), zlib.crc32(salt.encode())])


@dataclass(frozen=True)
class DecodedFrames:
    frame_index: np.ndarray  # (N,)
    source_frame_index: np.ndarray  # (N,)
    width: int
    height: int
    source_width: int
    source_height: int
    intrinsics: tuple[float, float, float, float]


def decoded_frames(decoded: ArtifactDir) -> DecodedFrames:
    frames = decoded.read_table("frames.parquet", columns=["frame_index", "source_frame_index"])
    meta = decoded.read_table("video.parquet").to_pylist()[0]
    return DecodedFrames(
        frame_index=frames.column("frame_index").to_numpy(),
        source_frame_index=frames.column("source_frame_index").to_numpy(),
        width=meta["width"], height=meta["height"],
        source_width=meta["source_width"], source_height=meta["source_height"],
        intrinsics=(meta["fx"], meta["fy"], meta["cx"], meta["cy"]),
    )


def read_gt_images(gt_dir: str, name: str, column: str, source_frames: np.ndarray) -> list[bytes]:
    table = pq.read_table(os.path.join(gt_dir, name), columns=["frame_index", column])
    by_frame = dict(zip(table.column("frame_index").to_pylist(), table.column(column).to_pylist()))
    return [by_frame[int(i)] for i in source_frames]


def resize_nearest(image: np.ndarray, width: int, height: int) -> np.ndarray:
    import cv2

    if image.shape[1] == width and image.shape[0] == height:
        return image
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_NEAREST)
