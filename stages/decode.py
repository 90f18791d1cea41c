"""decode: read a video with PyAV into a frame table, the frames themselves, and the camera intrinsics.

Outputs (per video):

``frames.parquet``
    one row per kept frame: ``frame_index`` (0..N-1, what every later stage indexes by),
    ``source_frame_index`` (the frame's ordinal in the source video), ``timestamp_s`` (seconds from
    the first source frame) and ``jpeg`` (the upright, resized RGB frame as JPEG bytes).

``video.parquet``
    one row: ids, prompt, sizes, rotation, frame counts, fps, duration and the pinhole intrinsics
    ``fx, fy, cx, cy`` in pixels of the stored frames, with ``intrinsics_source`` saying where they
    came from ("manifest" or "default_hfov").

Frames are stored as JPEG bytes in Parquet rather than re-encoded to MP4: every later stage reads
frames by index (masks, point maps, network crops), JPEG gives independent random access with one
cheap decode per frame, encoding costs a few milliseconds a frame instead of a slow H.264 encode,
and a single Parquet file keeps the frame table and the pixels together under one completion record.

Manifest intrinsics are in pixels of the upright source video; they are scaled with the resize.
Without them the focal length comes from ``default_hfov_deg``, the horizontal field of view
(65 degrees: a 26-28 mm-equivalent phone main camera), with the principal point at the centre.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.fs as pafs
from pydantic import Field

from pipeline import progress
from pipeline.artifact import Artifact
from pipeline.corpus import VideoItem
from pipeline.stage import Inputs, Resources, Stage, StageError, StageParams, VideoContext
from workers.formats import FRAMES_SCHEMA, VIDEO_SCHEMA, encode_frame
from workers.tracks import Frames

FRAMES = Artifact("decode", "frames.parquet", FRAMES_SCHEMA)
VIDEO = Artifact("decode", "video.parquet", VIDEO_SCHEMA)

_CONTAINER_MAGIC: tuple[tuple[int, bytes], ...] = (
    (4, b"ftyp"),  # MP4 / MOV / M4V / 3GP
    (4, b"moov"),  # MOV without ftyp
    (4, b"mdat"),
    (4, b"wide"),
    (0, b"\x1a\x45\xdf\xa3"),  # Matroska / WebM (EBML)
    (0, b"RIFF"),  # AVI
    (0, b"FLV"),
    (0, b"\x00\x00\x01\xba"),  # MPEG program stream
    (0, b"\x00\x00\x01\xb3"),  # MPEG-1/2 elementary stream
    (0, b"\x00\x00\x00\x01"),  # H.264 / H.265 Annex B elementary stream
    (0, b"OggS"),
)
_TS_SYNC = 0x47


def looks_like_video_container(head: bytes) -> bool:
    """Whether the first bytes of a file carry the signature of a video container we can decode."""
    if any(head[offset : offset + len(magic)] == magic for offset, magic in _CONTAINER_MAGIC):
        return True
    return len(head) > 376 and head[0] == head[188] == head[376] == _TS_SYNC  # MPEG transport stream


class DecodeParams(StageParams):
    max_frames: int = Field(300, ge=1, description="clips with more frames are subsampled uniformly to this many")
    long_side: int = Field(
        640, ge=0, description="resize so the longer side has this many pixels (0: keep); never upscales"
    )
    default_hfov_deg: float = Field(
        65.0, gt=0, lt=180, description="horizontal field of view when the manifest has no intrinsics"
    )
    jpeg_quality: int = Field(90, ge=1, le=100, description="JPEG quality of the stored frames")


def subsample_indices(num_source_frames: int, max_frames: int) -> np.ndarray:
    """Source frame ordinals to keep: all of them, or ``max_frames`` spread uniformly (first and last kept)."""
    if num_source_frames <= max_frames:
        return np.arange(num_source_frames)
    return np.round(np.linspace(0, num_source_frames - 1, max_frames)).astype(np.int64)


def output_size(width: int, height: int, long_side: int) -> tuple[int, int]:
    """(width, height) after resizing the longer side to ``long_side`` (never upscaling), rounded to even."""
    scale = 1.0 if long_side == 0 else min(1.0, long_side / max(width, height))
    if scale == 1.0:
        return width, height
    return max(2, int(round(width * scale / 2)) * 2), max(2, int(round(height * scale / 2)) * 2)


def _open_source(uri: str) -> Any:
    """Check the file behind ``uri`` and open it; each way of being unusable has its own error code.

    Returns what ``av.open`` takes: the local path, or an open pyarrow file for remote stores.
    """
    try:
        fs, path = pafs.FileSystem.from_uri(uri if "://" in uri else os.path.abspath(uri))
        info = fs.get_file_info(path)
    except (OSError, ValueError) as exc:
        raise StageError("unreadable", f"cannot access {uri!r}: {exc}") from None
    if info.type == pafs.FileType.NotFound:
        raise StageError("missing", f"video file {uri!r} does not exist; fix the corpus entry or restore the file")
    if info.type == pafs.FileType.Directory:
        raise StageError("unreadable", f"{uri!r} is a directory, not a video file")
    if info.size == 0:
        raise StageError("empty", f"video file {uri!r} is empty (0 bytes); re-download or remove it")
    try:
        handle = fs.open_input_file(path)
        head = handle.read(512)
        handle.seek(0)
    except OSError as exc:
        raise StageError("unreadable", f"video file {uri!r} cannot be read: {exc}") from None
    local = isinstance(fs, pafs.LocalFileSystem)
    is_video = looks_like_video_container(head)
    if local or not is_video:
        handle.close()
    if not is_video:
        raise StageError(
            "not_video",
            f"{uri!r} is not a video file: its first bytes match no video container "
            "(MP4/MOV, MKV/WebM, AVI, MPEG-TS/PS, FLV, Ogg)",
        )
    return path if local else handle


def check_intrinsics(video: VideoItem, fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> None:
    """Refuse manifest intrinsics no camera has: focal lengths outside 0.05-50 image widths (fields of view of
    about 170 to 1 degrees) or a principal point more than half the image outside it."""
    problems = []
    for name, focal in (("fx", fx), ("fy", fy)):
        if not 0.05 * width <= focal <= 50 * width:
            problems.append(f"{name} {focal:g} px is not within 0.05-50 times the width ({width} px)")
    for name, centre, size in (("cx", cx, width), ("cy", cy, height)):
        if not -0.5 * size <= centre <= 1.5 * size:
            problems.append(f"{name} {centre:g} px lies far outside the image ({size} px)")
    if problems:
        raise StageError(
            "implausible_intrinsics",
            f"{video.video_id}: the manifest's intrinsics are implausible for a "
            f"{width}x{height} video: {'; '.join(problems)}. Give them in pixels of the source video, or leave "
            "fx, fy, cx, cy empty to use the default field of view",
        )


class Decode(Stage):
    """PyAV decode with uniform subsampling, upright rotation, resize and intrinsics."""

    name = "decode"
    version = "1"
    outputs = (FRAMES, VIDEO)
    Params = DecodeParams
    resources = Resources(num_cpus=1.0)
    params: DecodeParams

    def process(self, ctx: VideoContext) -> None:
        import av
        import cv2

        video = ctx.video
        source = _open_source(video.uri)
        try:
            container = av.open(source, mode="r")
        except (av.error.FFmpegError, ValueError) as exc:
            raise StageError("corrupt", f"video file {video.uri!r} is damaged and cannot be opened: {exc}") from None
        with container:
            if not container.streams.video:
                raise StageError("not_video", f"{video.uri!r} holds no video stream")
            stream = container.streams.video[0]
            num_source = self._count_frames(container, stream, video.uri)
            container.seek(0)
            keep = subsample_indices(num_source, self.params.max_frames)
            frames, meta = self._decode(container, stream, keep, num_source, video, cv2)
        ctx.output.write_table(FRAMES, pa.Table.from_pydict(frames, schema=FRAMES_SCHEMA))
        ctx.output.write_table(VIDEO, pa.Table.from_pylist([meta], schema=VIDEO_SCHEMA))
        ctx.frames = len(frames["frame_index"])

    @staticmethod
    def _count_frames(container: Any, stream: Any, uri: str) -> int:
        """Frames in the stream, by demuxing packets (exact, and far cheaper than decoding); a file that holds
        fewer frames than its own index lists was cut short and is refused rather than read as a shorter clip."""
        import av

        try:
            count = sum(1 for packet in container.demux(stream) if packet.size > 0)
        except av.error.FFmpegError as exc:
            raise StageError("corrupt", f"video file {uri!r} is damaged: demuxing failed: {exc}") from None
        if count == 0:
            raise StageError("corrupt", f"video file {uri!r} has a video stream with no frames")
        declared = int(stream.frames or 0)
        if declared and count < declared - max(1, declared // 100):
            raise StageError(
                "truncated",
                f"video file {uri!r} holds {count} of the {declared} frames its index lists: "
                "it was cut short (an interrupted download or copy); fetch it again",
            )
        return count

    def _decode(
        self, container: Any, stream: Any, keep: np.ndarray, num_source: int, video: VideoItem, cv2: Any
    ) -> tuple[dict[str, list[Any]], dict[str, Any]]:
        import av

        stream.thread_type = "AUTO"
        wanted = {int(i) for i in keep}
        last_wanted = int(keep[-1])
        frame_idx: list[int] = []
        source_idx: list[int] = []
        times: list[float] = []
        jpegs: list[bytes] = []
        rotation = 0
        first_time: float | None = None
        src_w = src_h = out_w = out_h = 0
        ordinal = -1
        try:
            for frame in container.decode(stream):
                ordinal += 1
                if first_time is None:
                    first_time = frame.time if frame.time is not None else 0.0
                    rotation = int(round((frame.rotation or 0) / 90.0)) % 4 * 90
                if ordinal not in wanted:
                    if ordinal >= last_wanted:
                        break
                    continue
                rgb = frame.to_ndarray(format="rgb24")
                if rotation:
                    rgb = np.ascontiguousarray(np.rot90(rgb, k=rotation // 90))
                src_h, src_w = rgb.shape[:2]
                out_w, out_h = output_size(src_w, src_h, self.params.long_side)
                if (out_w, out_h) != (src_w, src_h):
                    rgb = cv2.resize(rgb, (out_w, out_h), interpolation=cv2.INTER_AREA)
                frame_idx.append(len(frame_idx))
                source_idx.append(ordinal)
                progress.advance(len(frame_idx), len(keep))
                times.append((frame.time - first_time) if frame.time is not None else math.nan)
                jpegs.append(encode_frame(rgb, self.params.jpeg_quality))
                if ordinal >= last_wanted:
                    break
        except av.error.FFmpegError as exc:
            raise StageError(
                "corrupt", f"video file {video.uri!r} is damaged: decoding failed after {ordinal + 1} frames: {exc}"
            ) from None
        if not jpegs:
            raise StageError("corrupt", f"video file {video.uri!r} is damaged: no frame could be decoded")
        source_fps = video.fps or float(stream.average_rate or stream.guessed_rate or 0) or None
        if video.fps is not None or any(math.isnan(t) for t in times):
            if source_fps is None:
                raise StageError("no_fps", f"{video.uri!r} has no frame rate; give one in the manifest's 'fps' column")
            times = [i / source_fps for i in source_idx]
        if source_fps is None:
            span = times[-1] - times[0]
            source_fps = (source_idx[-1] - source_idx[0]) / span if span > 0 else 30.0
        fx, fy, cx, cy, intrinsics_source = self._intrinsics(video, src_w, src_h, out_w, out_h)
        meta: dict[str, Any] = {
            "video_id": video.video_id,
            "uri": video.uri,
            "prompt": video.prompt,
            "width": out_w,
            "height": out_h,
            "source_width": src_w,
            "source_height": src_h,
            "rotation_deg": rotation,
            "num_frames": len(jpegs),
            "num_source_frames": num_source,
            "source_fps": source_fps,
            "duration_s": num_source / source_fps,
            "fx": fx,
            "fy": fy,
            "cx": cx,
            "cy": cy,
            "intrinsics_source": intrinsics_source,
            "depth_uri": video.depth_uri,
        }
        frames: dict[str, list[Any]] = {
            "frame_index": frame_idx,
            "source_frame_index": source_idx,
            "timestamp_s": times,
            "jpeg": jpegs,
        }
        return frames, meta

    def _intrinsics(
        self, video: VideoItem, src_w: int, src_h: int, out_w: int, out_h: int
    ) -> tuple[float, float, float, float, str]:
        sx, sy = out_w / src_w, out_h / src_h
        if video.intrinsics is not None:
            fx, fy, cx, cy = video.intrinsics
            check_intrinsics(video, fx, fy, cx, cy, src_w, src_h)
            return fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5, "manifest"
        f = (out_w / 2.0) / math.tan(math.radians(self.params.default_hfov_deg) / 2.0)
        return f, f, (out_w - 1) / 2.0, (out_h - 1) / 2.0, "default_hfov"


def read_frames(inputs: Inputs) -> Frames:
    """The decoded video of a reader that declares ``FRAMES`` and ``VIDEO``; pixels are read when first used."""
    table = inputs.read_table(FRAMES, columns=["frame_index", "source_frame_index", "timestamp_s"])
    meta = inputs.read_table(VIDEO).to_pylist()[0]
    return Frames(
        frame_index=table.column("frame_index").to_numpy(),
        source_frame_index=table.column("source_frame_index").to_numpy(),
        timestamp_s=table.column("timestamp_s").to_numpy(),
        width=int(meta["width"]),
        height=int(meta["height"]),
        source_width=int(meta["source_width"]),
        source_height=int(meta["source_height"]),
        intrinsics=(float(meta["fx"]), float(meta["fy"]), float(meta["cx"]), float(meta["cy"])),
        intrinsics_source=str(meta["intrinsics_source"]),
        load_jpegs=lambda: inputs.read_table(FRAMES, columns=["jpeg"]).column("jpeg").to_pylist(),
    )
