"""The capture's own depth (the manifest's ``depth_uri``) per decoded frame, for the backends that use it.

``depth_uri`` names a ``depth.parquet`` of 16-bit PNGs with their metric scale (``GT_DEPTH_SCHEMA``,
as ``compose import`` and ``compose synth`` write it), indexed by source frame.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from pipeline.corpus import VideoItem
from pipeline.stage import StageError
from workers.datasets.gt_corpus import read_depth_table
from workers.formats import decode_depth, resize_nearest
from workers.tracks import Frames


def captured_depths(
    video: VideoItem, frames: Frames, backend_key: str, indices: Sequence[int] | None = None
) -> Iterator[np.ndarray]:
    """Per decoded frame (H, W) float32 depth in metres at the decoded size (0: none); with ``indices``,
    only those frames', in that order (the others are not decoded).

    ``backend_key`` (e.g. ``stages.pointmap.backend``) is what the error tells the user to change
    when the video has no depth."""
    if video.depth_uri is None:
        raise StageError(
            "no_depth",
            f"{backend_key} needs captured depth for {video.video_id!r}: give the manifest a 'depth_uri' "
            f"column pointing to its depth.parquet, or choose another {backend_key}",
        )
    try:
        pngs, scale = read_depth_table(video.depth_uri, frames.source_frame_index)
    except FileNotFoundError:
        raise StageError(
            "no_depth",
            f"the depth file {video.depth_uri!r} of {video.video_id!r} does not exist; fix the "
            f"manifest's depth_uri or choose another {backend_key}",
        ) from None
    chosen = pngs if indices is None else [pngs[k] for k in indices]
    return (resize_nearest(decode_depth(png, scale), frames.width, frames.height) for png in chosen)
