"""A corpus with ground truth: what the synthetic generator and the dataset loaders write.

Layout (``<corpus>`` is what ``compose run`` and ``compose eval --gt`` take)::

    <corpus>/manifest.csv                  uri, video_id, prompt, fps, fx, fy, cx, cy, depth_uri, gt_uri
    <corpus>/dataset.json                  {"name": ..., "format": "compose-gt/1", "source": ...}
    <corpus>/videos/<video_id>.mp4         the RGB frames, H.264
    <corpus>/gt/<video_id>/object_pose.parquet   GT_POSE_SCHEMA  (T_cam_obj, OpenCV camera frame)
    <corpus>/gt/<video_id>/hand_joints.parquet   GT_HAND_SCHEMA  (21 joints, MediaPipe / OpenPose order)
    <corpus>/gt/<video_id>/depth.parquet         GT_DEPTH_SCHEMA (16-bit PNG, lossless at its scale)
    <corpus>/gt/<video_id>/masks.parquet         GT_MASK_SCHEMA  (0 background, 1 object, 2 hand)
    <corpus>/gt/<video_id>/object_mesh.ply       the object's mesh in its own frame, when known

Ground truth is indexed by ``frame_index`` = the frame's ordinal in the video, the same number
decode stores as ``source_frame_index``. Depth and masks are optional. The manifest's ``gt_uri``
names each video's folder; ``GroundTruth.of(video)`` is the one way the pipeline reads it.
"""

from __future__ import annotations

import csv
import filecmp
import json
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from pipeline.corpus import VideoItem
from pipeline.stage import StageError
from workers.formats import (
    GT_DEPTH_SCHEMA,
    GT_HAND_SCHEMA,
    GT_MASK_SCHEMA,
    GT_POSE_SCHEMA,
    JOINTS_2D,
    JOINTS_3D,
    QUAT,
    VEC3,
    column_array,
    encode_depth,
    encode_labels,
    fixed_list,
)
from workers.geometry.camera import project
from workers.geometry.hand import NUM_JOINTS
from workers.video_io import encode_mp4

FORMAT = "compose-gt/1"
MANIFEST_FIELDS = ("uri", "video_id", "prompt", "fps", "fx", "fy", "cx", "cy", "depth_uri", "gt_uri")
DEFAULT_DEPTH_SCALE_M = 1e-4


@dataclass
class GTVideo:
    """One video with ground truth, as the loaders and the generator hand it to ``write_gt_video``.

    ``frames`` yields, per frame, ``(rgb, depth_m, mask)``: (H, W, 3) uint8 RGB; (H, W) float depth
    in metres (0 or NaN: no depth) or None; (H, W) uint8 labels or None. Frames are consumed
    once, in order, so a loader or renderer never holds a whole video in memory.
    """

    video_id: str
    frames: Iterable[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]
    fps: float
    intrinsics: tuple[float, float, float, float]
    prompt: str | None
    quat_xyzw: np.ndarray  # (T, 4)
    t_xyz_m: np.ndarray  # (T, 3)
    pose_valid: np.ndarray  # (T,)
    joints_cam_m: np.ndarray | None = None  # (T, 21, 3)
    joints_valid: np.ndarray | None = None  # (T,)
    handedness: str = "right"
    depth_scale_m: float = DEFAULT_DEPTH_SCALE_M
    extra_pose_columns: dict[str, np.ndarray] = field(default_factory=dict)
    """More per-frame columns for object_pose.parquet: 1-D arrays, or (T, k) arrays as fixed-size lists.
    They are read after every frame was consumed, so a renderer may fill them in while it renders."""
    mesh: tuple[np.ndarray, np.ndarray] | None = None
    """The object's (V, 3) vertices and (F, 3) triangles in its own frame, written as object_mesh.ply."""


def write_ply(path: str, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """ASCII PLY of a triangle mesh (metres, object frame): readable by open3d, trimesh, MeshLab."""
    with open(path, "w") as f:
        f.write(
            f"ply\nformat ascii 1.0\nelement vertex {len(vertices)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(triangles)}\nproperty list uchar int vertex_indices\nend_header\n"
        )
        f.writelines(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in vertices)
        f.writelines(f"3 {a} {b} {c}\n" for a, b, c in triangles)


def read_ply_vertices(path: str) -> np.ndarray:
    """(V, 3) vertices of an ASCII PLY as ``write_ply`` writes it."""
    with open(path) as f:
        lines = f.read().splitlines()
    count = int(next(line for line in lines if line.startswith("element vertex")).split()[-1])
    start = lines.index("end_header") + 1
    return np.array([[float(v) for v in line.split()[:3]] for line in lines[start : start + count]])


def write_gt_video(corpus_dir: str, video: GTVideo) -> dict:
    """Write one video and its ground truth; returns its manifest row (relative URIs)."""
    gt_dir = os.path.join(corpus_dir, "gt", video.video_id)
    os.makedirs(gt_dir, exist_ok=True)
    os.makedirs(os.path.join(corpus_dir, "videos"), exist_ok=True)
    uri = f"videos/{video.video_id}.mp4"
    depth_blobs: list[bytes] = []
    mask_blobs: list[bytes] = []

    def rgb_frames():
        for rgb, depth, mask in video.frames:
            if depth is not None:
                depth_blobs.append(encode_depth(depth, video.depth_scale_m))
            if mask is not None:
                mask_blobs.append(encode_labels(mask))
            yield rgb

    frames = encode_mp4(os.path.join(corpus_dir, uri), rgb_frames(), video.fps)
    for name, blobs in (("depth", depth_blobs), ("masks", mask_blobs)):
        if blobs and len(blobs) != frames:
            raise ValueError(f"{video.video_id}: {frames} frames but {len(blobs)} {name} images")
    if len(video.quat_xyzw) != frames:
        raise ValueError(f"{video.video_id}: {frames} frames but {len(video.quat_xyzw)} poses")
    index = np.arange(frames, dtype=np.int32)
    columns = {
        "frame_index": pa.array(index),
        "timestamp_s": pa.array(index / video.fps),
        "quat_xyzw": fixed_list(video.quat_xyzw, QUAT),
        "t_xyz_m": fixed_list(video.t_xyz_m, VEC3),
        "valid": pa.array(np.asarray(video.pose_valid, dtype=bool)),
    }
    pose = pa.Table.from_pydict(columns, schema=GT_POSE_SCHEMA)
    for name, values in video.extra_pose_columns.items():
        values = np.asarray(values)
        column = pa.array(values) if values.ndim == 1 else fixed_list(values, pa.list_(pa.float64(), values.shape[1]))
        pose = pose.append_column(name, column)
    pq.write_table(pose, os.path.join(gt_dir, "object_pose.parquet"))
    if video.joints_cam_m is not None:
        joints = np.asarray(video.joints_cam_m, dtype=np.float64)
        valid = np.ones(frames, bool) if video.joints_valid is None else np.asarray(video.joints_valid, bool)
        hands = pa.Table.from_pydict(
            {
                "frame_index": pa.array(index),
                "joints_cam_m": fixed_list(joints, JOINTS_3D),
                "joints_px": fixed_list(np.nan_to_num(project(joints, video.intrinsics)), JOINTS_2D),
                "valid": pa.array(valid),
                "handedness": pa.array([video.handedness] * frames),
            },
            schema=GT_HAND_SCHEMA,
        )
        pq.write_table(hands, os.path.join(gt_dir, "hand_joints.parquet"))
    depth_uri = None
    if depth_blobs:
        table = pa.Table.from_pydict(
            {"frame_index": pa.array(index), "depth_png": depth_blobs, "depth_scale_m": [video.depth_scale_m] * frames},
            schema=GT_DEPTH_SCHEMA,
        )
        pq.write_table(table, os.path.join(gt_dir, "depth.parquet"))
        depth_uri = f"gt/{video.video_id}/depth.parquet"
    if mask_blobs:
        table = pa.Table.from_pydict({"frame_index": pa.array(index), "mask_png": mask_blobs}, schema=GT_MASK_SCHEMA)
        pq.write_table(table, os.path.join(gt_dir, "masks.parquet"))
    if video.mesh is not None:
        write_ply(os.path.join(gt_dir, "object_mesh.ply"), *video.mesh)
    fx, fy, cx, cy = video.intrinsics
    return {
        "uri": uri,
        "video_id": video.video_id,
        "prompt": video.prompt,
        "fps": video.fps,
        "fx": fx,
        "fy": fy,
        "cx": cx,
        "cy": cy,
        "depth_uri": depth_uri,
        "gt_uri": f"gt/{video.video_id}",
    }


OnVideo = Callable[[dict], None]
"""Called with each video's manifest row once the video is written (a command's progress line)."""


def write_gt_corpus(
    corpus_dir: str, videos: Iterator[GTVideo], name: str, source: str, on_video: OnVideo | None = None
) -> str:
    """Write every video, then the manifest and ``dataset.json``; returns the manifest path.

    Everything is built in a staging folder first and then moved into ``corpus_dir`` file by file,
    leaving files whose bytes did not change untouched, so regenerating the same corpus keeps a
    pipeline run over it fully cached.
    """
    return publish_gt_corpus(
        corpus_dir, lambda staging: (write_gt_video(staging, v) for v in videos), name, source, on_video
    )


def publish_gt_corpus(
    corpus_dir: str,
    write_videos: Callable[[str], Iterable[dict]],
    name: str,
    source: str,
    on_video: OnVideo | None = None,
) -> str:
    """``write_gt_corpus`` for a caller that writes the videos into the staging folder itself (in other
    processes, say): ``write_videos(staging)`` yields each video's manifest row, in manifest order."""
    os.makedirs(corpus_dir, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=corpus_dir, prefix=".staging-") as staging:
        rows = []
        for row in write_videos(staging):
            rows.append(row)
            if on_video is not None:
                on_video(row)
        if not rows:
            raise ValueError(f"no videos to write into {corpus_dir!r}")
        with open(os.path.join(staging, "manifest.csv"), "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(MANIFEST_FIELDS))
            writer.writeheader()
            writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
        with open(os.path.join(staging, "dataset.json"), "w") as f:
            json.dump({"name": name, "format": FORMAT, "source": source, "videos": len(rows)}, f, indent=2)
        _move_changed_files(staging, corpus_dir)
    return os.path.join(corpus_dir, "manifest.csv")


def _move_changed_files(source_dir: str, target_dir: str) -> None:
    for folder, _, names in os.walk(source_dir):
        relative = os.path.relpath(folder, source_dir)
        os.makedirs(os.path.join(target_dir, relative), exist_ok=True)
        for name in names:
            new, old = os.path.join(folder, name), os.path.join(target_dir, relative, name)
            if os.path.exists(old) and filecmp.cmp(new, old, shallow=False):
                continue
            os.replace(new, old)


@dataclass(frozen=True)
class GTPoses:
    frame_index: np.ndarray  # (T,)
    quat_xyzw: np.ndarray  # (T, 4)
    t_xyz_m: np.ndarray  # (T, 3)
    valid: np.ndarray  # (T,)


def dataset_name(corpus_dir: str) -> str:
    """The corpus's dataset name from ``dataset.json``, or its folder name."""
    try:
        with open(os.path.join(corpus_dir, "dataset.json")) as f:
            return str(json.load(f)["name"])
    except (OSError, KeyError, json.JSONDecodeError):
        return os.path.basename(os.path.normpath(corpus_dir))


def _rows_of(frame_index: np.ndarray, source_frames: np.ndarray, what: str) -> np.ndarray:
    rows = {int(f): k for k, f in enumerate(frame_index)}
    missing = [int(f) for f in source_frames if int(f) not in rows]
    if missing:
        raise ValueError(f"{what} has no row for source frames {missing[:5]}")
    return np.array([rows[int(f)] for f in source_frames], dtype=np.int64)


class GroundTruth:
    """A video's ground-truth folder (``object_pose.parquet`` and the optional tables of the layout above),
    read at given source frames. The folder is the manifest's ``gt_uri``: a local path or a pyarrow.fs URI."""

    def __init__(self, uri: str, video_id: str = ""):
        self.uri = uri
        self.video_id = video_id
        self.fs, self.root = pafs.FileSystem.from_uri(uri if "://" in uri else os.path.abspath(uri))

    @classmethod
    def of(cls, video: VideoItem, needed_by: str) -> GroundTruth:
        """The video's ground truth, or a ``no_ground_truth`` failure saying what needs it and how to provide it."""
        if video.gt_uri is None:
            raise StageError(
                "no_ground_truth",
                f"{needed_by} needs ground truth, but video {video.video_id!r} has none: give the "
                "manifest a 'gt_uri' column (compose synth and compose import write it)",
            )
        truth = cls(video.gt_uri, video.video_id)
        if not truth.has("object_pose.parquet"):
            raise StageError(
                "no_ground_truth",
                f"{needed_by} needs ground truth, but {video.gt_uri!r} (the manifest's gt_uri of "
                f"{video.video_id!r}) holds no object_pose.parquet",
            )
        return truth

    def has(self, name: str) -> bool:
        return self.fs.get_file_info(f"{self.root}/{name}").type == pafs.FileType.File

    def table(self, name: str, columns: list[str] | None = None) -> pa.Table:
        return pq.read_table(f"{self.root}/{name}", columns=columns, filesystem=self.fs)

    def _at(self, name: str, columns: list[str] | None, source_frames: np.ndarray) -> pa.Table:
        table = self.table(name, columns)
        rows = _rows_of(table.column("frame_index").to_numpy(), source_frames, f"{self.video_id} {name}")
        return table.take(pa.array(rows))

    def poses(self) -> GTPoses:
        table = self.table("object_pose.parquet", ["frame_index", "quat_xyzw", "t_xyz_m", "valid"])
        return GTPoses(
            frame_index=table.column("frame_index").to_numpy(),
            quat_xyzw=column_array(table, "quat_xyzw", (4,)),
            t_xyz_m=column_array(table, "t_xyz_m", (3,)),
            valid=table.column("valid").to_numpy(zero_copy_only=False).astype(bool),
        )

    def poses_at(self, source_frames: np.ndarray) -> GTPoses:
        """``T_cam_obj`` at the given source frames (in their order); ValueError names missing ones."""
        poses = self.poses()
        take = _rows_of(poses.frame_index, source_frames, f"video {self.video_id}: ground truth")
        return GTPoses(poses.frame_index[take], poses.quat_xyzw[take], poses.t_xyz_m[take], poses.valid[take])

    def camera_poses_at(self, source_frames: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The camera's world pose (xyzw, metres) at the given frames, when the corpus records it."""
        table = self.table("object_pose.parquet")
        if "cam_quat_xyzw" not in table.column_names:
            return None
        take = _rows_of(table.column("frame_index").to_numpy(), source_frames, f"{self.video_id} camera poses")
        return column_array(table, "cam_quat_xyzw", (4,))[take], column_array(table, "cam_t_xyz_m", (3,))[take]

    def hands_at(self, source_frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        """(joints (T, 21, 3) camera metres, valid (T,), handedness) at the given frames."""
        table = self._at("hand_joints.parquet", None, source_frames)
        return (
            column_array(table, "joints_cam_m", (NUM_JOINTS, 3)),
            table.column("valid").to_numpy(zero_copy_only=False).astype(bool),
            str(table.column("handedness")[0].as_py()) if len(table) else "right",
        )

    def labels_at(self, source_frames: np.ndarray) -> list[bytes]:
        """Per frame the PNG of its labels (0 background, 1 object, 2 hand)."""
        return self._at("masks.parquet", ["frame_index", "mask_png"], source_frames).column("mask_png").to_pylist()

    def depth_at(self, source_frames: np.ndarray) -> tuple[list[bytes], float]:
        """Per frame the 16-bit depth PNG, and its metric scale."""
        return read_depth_table(f"{self.uri.rstrip('/')}/depth.parquet", source_frames)


def read_depth_table(uri: str, source_frames: np.ndarray) -> tuple[list[bytes], float]:
    """A depth file (``GT_DEPTH_SCHEMA``: a manifest's ``depth_uri`` or a ground truth's ``depth.parquet``)
    at the given source frames: per frame the 16-bit PNG, and the metric size of its unit."""
    fs, path = pafs.FileSystem.from_uri(uri if "://" in uri else os.path.abspath(uri))
    if fs.get_file_info(path).type != pafs.FileType.File:
        raise FileNotFoundError(f"no depth file at {uri!r}")
    table = pq.read_table(path, columns=["frame_index", "depth_png", "depth_scale_m"], filesystem=fs)
    table = table.take(pa.array(_rows_of(table.column("frame_index").to_numpy(), source_frames, f"depth file {uri!r}")))
    scale = float(table.column("depth_scale_m")[0].as_py()) if len(table) else 1.0
    return table.column("depth_png").to_pylist(), scale
