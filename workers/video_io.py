"""Writing RGB frames to H.264 MP4 files with PyAV, deterministically."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable

import numpy as np


@contextlib.contextmanager
def open_mp4_writer(path: str, fps: float, keyframe_interval: int | None = None):
    """Yield ``write(frame)`` that appends (H, W, 3) uint8 RGB frames to an H.264 MP4, with a keyframe every
    ``keyframe_interval`` frames when given (x264's own choice otherwise: few keyframes, small files; a
    dataset read at random frames wants them close, as lerobot's own writer does with 2).

    Deterministic: x264 runs single-threaded and without its assembly kernels (``no-asm``). With
    them, identical frames encoded right after process start-up gave different bytes from run to
    run on this machine (threads=1 included); the C paths are repeatable, at a cost in encoding
    speed that is small for the clip sizes this project writes. The size comes from the first
    frame; odd sizes are cropped by one pixel, since yuv420p needs even dimensions.
    """
    import fractions

    import av

    rate = fractions.Fraction(fps).limit_denominator(1001)
    with av.open(path, mode="w") as container:
        options = {"crf": "20", "preset": "veryfast", "threads": "1", "x264opts": "no-asm"}
        if keyframe_interval is not None:
            options["g"] = str(keyframe_interval)
        stream = container.add_stream("libx264", rate=rate, options=options)
        stream.pix_fmt = "yuv420p"
        stream.thread_count = 1
        size: list[int] = []
        written = [0]

        def write(frame: np.ndarray) -> None:
            if not size:
                size.extend((frame.shape[1] // 2 * 2, frame.shape[0] // 2 * 2))
                stream.width, stream.height = size
            image = np.ascontiguousarray(frame[: size[1], : size[0], :3])
            video_frame = av.VideoFrame.from_ndarray(image, format="rgb24")
            video_frame.pts = written[0]
            written[0] += 1
            for packet in stream.encode(video_frame):
                container.mux(packet)

        yield write
        for packet in stream.encode():
            container.mux(packet)


def encode_mp4(path: str, frames: Iterable[np.ndarray], fps: float, keyframe_interval: int | None = None) -> int:
    """Encode (H, W, 3) uint8 RGB frames as an H.264 MP4; returns the number of frames written."""
    count = 0
    with open_mp4_writer(path, fps, keyframe_interval) as write:
        for frame in frames:
            write(frame)
            count += 1
    return count
