"""Writing RGB frames to H.264 or AV1 MP4 files with PyAV, deterministically."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable
from typing import Literal

import numpy as np

Codec = Literal["h264", "av1"]


def codec_options(codec: Codec) -> tuple[str, dict[str, str]]:
    """(PyAV encoder, its options). H.264: x264 at CRF 20. AV1: SVT-AV1 as lerobot's own writer sets it
    (CRF 30, preset 12), on one thread (``lp=1``: the same bytes in every process, checked), its console
    banner off (``SVT_LOG=1``: errors only) unless the caller set ``SVT_LOG``."""
    if codec == "av1":
        os.environ.setdefault("SVT_LOG", "1")
        return "libsvtav1", {"crf": "30", "preset": "12", "svtav1-params": "lp=1"}
    return "libx264", {"crf": "20", "preset": "veryfast", "threads": "1", "x264opts": "no-asm"}


@contextlib.contextmanager
def open_mp4_writer(path: str, fps: float, keyframe_interval: int | None = None, codec: Codec = "h264"):
    """Yield ``write(frame)`` that appends (H, W, 3) uint8 RGB frames to an MP4 (H.264 or AV1, yuv420p),
    with a keyframe every ``keyframe_interval`` frames when given (the encoder's own choice otherwise:
    few keyframes, small files; a dataset read at random frames wants them close, as lerobot's own
    writer does with 2).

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
        encoder, options = codec_options(codec)
        if keyframe_interval is not None:
            options["g"] = str(keyframe_interval)
        stream = container.add_stream(encoder, rate=rate, options=options)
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


def encode_mp4(
    path: str, frames: Iterable[np.ndarray], fps: float, keyframe_interval: int | None = None, codec: Codec = "h264"
) -> int:
    """Encode (H, W, 3) uint8 RGB frames as an MP4; returns the number of frames written."""
    count = 0
    with open_mp4_writer(path, fps, keyframe_interval, codec) as write:
        for frame in frames:
            write(frame)
            count += 1
    return count
