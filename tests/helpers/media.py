"""Small test clips written with PyAV, and the damaged files the bad-input tests need."""

from __future__ import annotations

import fractions
import struct
from pathlib import Path

import av
import numpy as np


def frame_pattern(i: int, width: int, height: int) -> np.ndarray:
    """A frame whose mean brightness encodes its index, with a white square in the top-left corner."""
    img = np.full((height, width, 3), (i * 7) % 200 + 20, np.uint8)
    img[: height // 4, : width // 4] = 255
    return img


def write_clip(
    path: Path, frames: int = 10, width: int = 64, height: int = 48, fps: float = 25.0, faststart: bool = False
) -> Path:
    """An H.264 MP4 of ``frame_pattern`` frames; ``faststart`` puts its index before the frames, as for streaming."""
    with av.open(str(path), mode="w", options={"movflags": "faststart"} if faststart else {}) as container:
        stream = container.add_stream(
            "libx264",
            rate=fractions.Fraction(fps).limit_denominator(1001),
            options={"threads": "1", "preset": "ultrafast"},
        )
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        for i in range(frames):
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame_pattern(i, width, height), format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def set_display_rotation(path: Path, degrees_clockwise: int) -> None:
    """Rewrite the MP4 track header's display matrix in place, as phones do for portrait video."""
    data = bytearray(path.read_bytes())
    at = data.find(b"tkhd")
    assert at > 0 and data[at + 4] == 0, "expected a version-0 tkhd box"
    one, zero = 0x10000, 0
    matrices = {
        0: (one, zero, zero, zero, one, zero),
        90: (zero, one, zero, -one, zero, zero),
        180: (-one, zero, zero, zero, -one, zero),
        270: (zero, -one, zero, one, zero, zero),
    }
    a, b, u, c, d, v = matrices[degrees_clockwise]
    matrix = struct.pack(">9i", a, b, u, c, d, v, 0, 0, 0x40000000)
    start = at + 4 + 40
    data[start : start + 36] = matrix
    path.write_bytes(bytes(data))


def write_bad_inputs(folder: Path, good: Path) -> dict[str, Path]:
    """One file for each way a corpus entry can be unusable, keyed by the expected error code."""
    folder.mkdir(parents=True, exist_ok=True)
    blob = good.read_bytes()
    truncated = folder / "truncated.mp4"
    truncated.write_bytes(blob[: len(blob) // 3])
    streamable = write_clip(folder / "streamable.mp4", frames=24, faststart=True).read_bytes()
    cut = folder / "cut_short.mp4"
    cut.write_bytes(streamable[: int(len(streamable) * 0.6)])
    empty = folder / "empty.mp4"
    empty.write_bytes(b"")
    text = folder / "notes.mp4"
    text.write_text("this is a text file that someone named .mp4\n" * 40)
    directory = folder / "folder.mp4"
    directory.mkdir(exist_ok=True)
    return {
        "corrupt": truncated,
        "truncated": cut,
        "empty": empty,
        "not_video": text,
        "unreadable": directory,
        "missing": folder / "gone.mp4",
    }
