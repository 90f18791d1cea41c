"""The data formats of the pipeline's artifacts and corpora: Arrow schemas, image codecs, JSON side-file
models, and numpy converters. Every table the stages, loaders and exports write has its schema here,
so readers and writers can never disagree; the stages own the ``Artifact`` constants that bind a
file name and one of these schemas to the stage that writes it.

Per video, one row per decoded frame unless said otherwise:

- ``FRAMES_SCHEMA`` (decode): ``frame_index`` (0..N-1, what every later stage indexes by),
  ``source_frame_index`` (the frame's ordinal in the source video, which ground truth is indexed
  by), ``timestamp_s`` and ``jpeg`` (the upright, resized RGB frame);
- ``VIDEO_SCHEMA`` (decode, one row): ids, prompt, sizes, rotation, frame counts, fps, duration and the
  pinhole intrinsics in pixels of the stored frames with ``intrinsics_source``;
- ``MASKS_SCHEMA`` (mask): ``mask_png`` (8-bit PNG, 255 = object; empty without a mask), ``area_px``,
  ``bbox_xyxy`` (inclusive-exclusive pixels; zeros without a mask), ``score``;
- ``POINTS_SCHEMA`` (pointmap): the object's points ``points_xyz_m`` (flattened (N, 3) float32, camera
  frame, metres up to the backend's scale), ``num_points``, ``centroid_xyz_m``, ``spread_m`` (RMS
  distance to the centroid: the paper's sigma_i), ``confidence`` and the camera pose ``T_cam0_cam``
  (``cam_quat_xyzw``, ``cam_t_xyz_m``) with ``cam_pose_valid``, and the support plane ``support_plane``
  (``n_x, n_y, n_z, d`` with ``n . x = d``, the normal facing the camera; NaN where none was seen);
- ``HANDS_SCHEMA`` (hands): ``detected`` (False: joints are NaN), ``joints_px``, ``joints_cam_m`` (21
  joints, MediaPipe / OpenPose order), ``handedness``, ``score``;
- ``TRAJECTORY_SCHEMA`` (compose): ``T_cam_obj`` as ``quat_xyzw`` and ``t_xyz_m`` (OpenCV
  camera frame), with ``frame_index``, ``source_frame_index``, ``timestamp_s`` and ``valid``;
- ``ANCHOR_TRAJECTORY_SCHEMA`` (anchor): the same, with the per-frame confidence: ``rotation_sigma_deg``
  (the predicted absolute rotation error), ``confidence`` (0..1) and ``confidence_cue`` (what drives the
  error: ``workers.compose.confidence.CAUSES``);
- ``PAIRS_SCHEMA`` (compose, per consecutive pair i -> j): the two rotation cues ``q_obj_xyzw`` (the
  object cue: flow or ICP) and ``q_hand_xyzw`` (weighted Procrustes), ``q_obj_filled_xyzw`` (the object cue
  with the hand's turn about the axes the cloud does not show: what is fused), ``alpha`` (weight of the hand
  cue), ``q_fused_xyzw``, ``obj_valid`` (False when the clouds had too few points), ``obj_from_flow``
  (the object cue is the flow cue's, not ICP's), ``hand_valid`` (False when either frame has no hand),
  ``joint_weights`` (21), and the rolling cue: ``rolling`` (the object rolls on the support plane: the
  fused rotation's turn about ``roll_axis``, frame i's camera axes, is that of ``q_roll_xyzw``, the turn its
  travel gives); relative rotations act in
  the camera frame, ``R_j = R_ij @ R_i``;
- ``TRANSLATION_SCHEMA`` (compose): ``centroid_xyz_m``, the learned residual ``delta_xyz_m``, ``observed``;
- ``ROBOT_SCHEMA`` (feasibility): the retargeted end effector, joints and per-frame checks;
- ``ROBOT_VIEW_SCHEMA`` (robot_view, one row per robot time step k / fps, not per frame): ``timestamp_s``
  (robot time), ``demonstration_s`` (the video time it replays), ``frame_index`` (the video frame nearest
  that time), the joints, end effector and gripper command there, and ``jpeg`` (the rendered robot view).

Ground-truth tables of a corpus (``gt/<video_id>/``), indexed by ``frame_index`` = source frame
ordinal: ``GT_POSE_SCHEMA``, ``GT_HAND_SCHEMA``, ``GT_DEPTH_SCHEMA`` (16-bit PNG depth with its
metric scale) and ``GT_MASK_SCHEMA`` (8-bit PNG labels: 0 background, 1 object, 2 hand).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from pydantic import BaseModel, ConfigDict, Field

from workers.geometry.hand import NUM_JOINTS
from workers.geometry.rolling import RollingParams

QUAT = pa.list_(pa.float64(), 4)
VEC3 = pa.list_(pa.float64(), 3)
PLANE = pa.list_(pa.float64(), 4)
JOINTS7 = pa.list_(pa.float64(), 7)
JOINTS_3D = pa.list_(pa.list_(pa.float64(), 3), NUM_JOINTS)
JOINTS_2D = pa.list_(pa.list_(pa.float64(), 2), NUM_JOINTS)

FRAMES_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("source_frame_index", pa.int32()),
        ("timestamp_s", pa.float64()),
        ("jpeg", pa.binary()),
    ]
)
VIDEO_SCHEMA = pa.schema(
    [
        ("video_id", pa.string()),
        ("uri", pa.string()),
        ("prompt", pa.string()),
        ("width", pa.int32()),
        ("height", pa.int32()),
        ("source_width", pa.int32()),
        ("source_height", pa.int32()),
        ("rotation_deg", pa.int32()),
        ("num_frames", pa.int32()),
        ("num_source_frames", pa.int32()),
        ("source_fps", pa.float64()),
        ("duration_s", pa.float64()),
        ("fx", pa.float64()),
        ("fy", pa.float64()),
        ("cx", pa.float64()),
        ("cy", pa.float64()),
        ("intrinsics_source", pa.string()),
        ("depth_uri", pa.string()),
    ]
)
MASKS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("mask_png", pa.binary()),
        ("area_px", pa.int32()),
        ("bbox_xyxy", pa.list_(pa.int32(), 4)),
        ("score", pa.float32()),
    ]
)
POINTS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("points_xyz_m", pa.list_(pa.float32())),
        ("num_points", pa.int32()),
        ("centroid_xyz_m", VEC3),
        ("spread_m", pa.float64()),
        ("confidence", pa.float32()),
        ("cam_quat_xyzw", QUAT),
        ("cam_t_xyz_m", VEC3),
        ("cam_pose_valid", pa.bool_()),
        ("support_plane", PLANE),
    ]
)
HANDS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("detected", pa.bool_()),
        ("joints_px", JOINTS_2D),
        ("joints_cam_m", JOINTS_3D),
        ("handedness", pa.string()),
        ("score", pa.float32()),
    ]
)
TRAJECTORY_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("source_frame_index", pa.int32()),
        ("timestamp_s", pa.float64()),
        ("quat_xyzw", QUAT),
        ("t_xyz_m", VEC3),
        ("valid", pa.bool_()),
    ]
)
ANCHOR_TRAJECTORY_SCHEMA = pa.schema(
    [
        *TRAJECTORY_SCHEMA,
        ("rotation_sigma_deg", pa.float64()),
        ("confidence", pa.float64()),
        ("confidence_cue", pa.string()),
    ]
)
PAIRS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("next_frame_index", pa.int32()),
        ("q_obj_xyzw", QUAT),
        ("q_obj_filled_xyzw", QUAT),
        ("q_hand_xyzw", QUAT),
        ("alpha", pa.float64()),
        ("q_fused_xyzw", QUAT),
        ("obj_valid", pa.bool_()),
        ("obj_from_flow", pa.bool_()),
        ("hand_valid", pa.bool_()),
        ("joint_weights", pa.list_(pa.float64(), NUM_JOINTS)),
        ("rolling", pa.bool_()),
        ("roll_axis", VEC3),
        ("q_roll_xyzw", QUAT),
    ]
)
TRANSLATION_SCHEMA = pa.schema(
    [("frame_index", pa.int32()), ("centroid_xyz_m", VEC3), ("delta_xyz_m", VEC3), ("observed", pa.bool_())]
)
ROBOT_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("timestamp_s", pa.float64()),
        ("eef_quat_xyzw", QUAT),
        ("eef_t_xyz_m", VEC3),
        ("joint_pos_rad", JOINTS7),
        ("joint_vel_rad_s", JOINTS7),
        ("position_residual_m", pa.float64()),
        ("rotation_residual_deg", pa.float64()),
        ("joint_limit_margin_rad", pa.float64()),
        ("manipulability", pa.float64()),
        ("reachable", pa.bool_()),
        ("singular", pa.bool_()),
        ("self_collision", pa.bool_()),
        ("table_collision", pa.bool_()),
        ("tracking_position_error_m", pa.float64()),
        ("tracking_rotation_error_deg", pa.float64()),
    ]
)

ROBOT_VIEW_SCHEMA = pa.schema(
    [
        ("timestamp_s", pa.float64()),
        ("demonstration_s", pa.float64()),
        ("frame_index", pa.int32()),
        ("joint_pos_rad", JOINTS7),
        ("eef_quat_xyzw", QUAT),
        ("eef_t_xyz_m", VEC3),
        ("gripper", pa.float32()),
        ("jpeg", pa.binary()),
    ]
)

GT_POSE_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("timestamp_s", pa.float64()),
        ("quat_xyzw", QUAT),
        ("t_xyz_m", VEC3),
        ("valid", pa.bool_()),
    ]
)
GT_HAND_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("joints_cam_m", JOINTS_3D),
        ("joints_px", JOINTS_2D),
        ("valid", pa.bool_()),
        ("handedness", pa.string()),
    ]
)
GT_DEPTH_SCHEMA = pa.schema([("frame_index", pa.int32()), ("depth_png", pa.binary()), ("depth_scale_m", pa.float64())])
GT_MASK_SCHEMA = pa.schema([("frame_index", pa.int32()), ("mask_png", pa.binary())])
GT_OBJECT_LABEL = 1
GT_HAND_LABEL = 2


# --- JSON side files -------------------------------------------------------------------------------------------


class SideFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Pose(SideFile):
    """A rigid transform: rotation as an xyzw quaternion, translation in metres."""

    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    t_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


class ComposeInfo(SideFile):
    """``compose.json``: the network compose ran, so later stages that run it again (anchor) use the same one."""

    checkpoint: str
    weights_sha256: str
    backbone_id: str | None = None
    window: int
    crop_margin: float
    fill_blind_turns: bool = False  # whether the object cue took the hand's turn where ICP is blind (as trained)
    rolling: RollingParams = RollingParams(enabled=False)  # the rolling cue as compose ran it (absent: off)


class AnchorSegment(BaseModel):
    """One anchor: its segment (first and last frame), the correction its direct estimate asked for, the part
    applied, the weight the gate gave it, and why."""

    start: int
    end: int
    proposed_deg: float
    applied_deg: float
    weight: float
    reason: str


class AnchorInfo(SideFile):
    """``anchor.json``: every anchor's decision, whether camera poses went into the world trajectory, and the
    per-frame confidence summarised (share of confident frames, the longest confident run)."""

    anchors: list[AnchorSegment]
    camera_poses: bool
    confident_deg: float
    confident_share: float
    longest_confident_frames: int
    cause_frames: dict[str, int]
    """Frames not confident, by the cause that drives their error."""


class GraspScore(SideFile):
    reachable_fraction: float
    min_manipulability: float


class FeasibilitySummary(SideFile):
    max_position_residual_m: float
    max_rotation_residual_deg: float
    min_manipulability: float
    min_joint_limit_margin_rad: float
    max_velocity_ratio: float = Field(description="largest |joint velocity| / its limit")
    max_acceleration_ratio: float
    demonstration_s: float | None = Field(None, description="the video's duration")
    duration_s: float | None = Field(None, description="the robot's: longer where retiming slowed it down")
    max_tracking_position_error_m: float | None = None
    mean_tracking_position_error_m: float | None = None


class FeasibilityVerdict(SideFile):
    """``feasibility.json``: whether a Franka Panda can execute the trajectory, and why not."""

    passed: bool
    reasons: list[str]
    retimed: bool = False
    """The robot had to go slower than ``time_scale`` times the demonstration somewhere (its limits)."""
    scale: float
    T_base_cam: Pose
    T_eef_obj: Pose
    grasp_search: list[GraspScore]
    summary: FeasibilitySummary


class VideoReport(SideFile):
    """``report.json``: the numbers the HTML report shows for one video."""

    video_id: str
    frames: int
    passed: bool
    reasons: list[str]
    mean_alpha: float | None
    feasibility: FeasibilitySummary
    scale: float
    ARE_deg: float | None = None
    ATE_m: float | None = None
    confident_share: float | None = None
    """Share of frames whose pose is confident (the anchor's confidence >= 0.5)."""
    longest_confident_frames: int | None = None
    doubtful_cue: str | None = None
    """What drives the error of most of the other frames."""
    camera_moving: bool | None = None
    """Whether the camera's motion was known and taken out of the world trajectory (the anchor's
    ``camera_poses``); false: the camera was taken as still."""


class RobotViewInfo(SideFile):
    """``robot_view.json``: the camera the robot view was rendered from (a pinhole with square pixels)."""

    camera: str = Field(description="the robot scene's camera name, or 'placement' (the retargeting's)")
    width: int
    height: int
    fps: int
    intrinsics: tuple[float, float, float, float] = Field(description="(fx, fy, cx, cy) in pixels")
    T_base_cam: Pose = Field(description="the camera in the robot base frame, OpenCV axes (x right, y down, z forward)")


EXPORT_VIDEOS_SCHEMA = pa.schema(
    [
        pa.field("video_id", pa.string(), nullable=False),
        pa.field("episode_index", pa.int64()),  # null: skipped
        pa.field("skipped", pa.string()),  # why the video is not an episode; null: exported
        pa.field("passed", pa.bool_()),  # its feasibility verdict (null: not read)
        pa.field("confident_share", pa.float64()),  # share of its frames with confidence >= 0.5
        pa.field("first_frame", pa.int64()),  # the video frame the episode starts at (cut_to_confident)
        pa.field("robot_duration_s", pa.float64()),  # the episode's length in robot time (frames k / fps)
        pa.field("video_duration_s", pa.float64()),  # the stretch of the video it replays
        pa.field("task", pa.string()),
        pa.field("length", pa.int64()),  # frames
    ]
)
"""``export_videos.parquet`` of the lerobot stage: one row per video, written as the export goes."""


class ExportRecord(SideFile):
    """``export.json`` of the lerobot stage: how many videos became episodes and how many were skipped, the
    first skipped ones with the reason (``export_videos.parquet`` has a row for every video)."""

    exported: int
    skipped: int
    skipped_first: dict[str, str] = Field(description="the first skipped videos by id, each with the reason")
    total_frames: int
    fps: int | None


# --- image codecs ----------------------------------------------------------------------------------------------


def _png(image: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def _imdecode(data: bytes, flags: int) -> np.ndarray:
    import cv2

    image = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    if image is None:
        raise ValueError("not a decodable image")
    return image


def encode_mask(mask: np.ndarray) -> bytes:
    """An (H, W) bool object mask as an 8-bit PNG (255 = object)."""
    return _png(np.where(mask, 255, 0).astype(np.uint8))


def decode_mask(data: bytes) -> np.ndarray | None:
    """(H, W) bool mask, or None for a frame without one (empty bytes)."""
    import cv2

    return None if not data else _imdecode(data, cv2.IMREAD_UNCHANGED) > 127


def encode_labels(labels: np.ndarray) -> bytes:
    """(H, W) uint8 labels (0 background, 1 object, 2 hand) as a PNG."""
    return _png(np.asarray(labels, np.uint8))


def decode_labels(data: bytes) -> np.ndarray:
    import cv2

    return _imdecode(data, cv2.IMREAD_UNCHANGED)


def encode_depth(depth_m: np.ndarray, scale_m: float) -> bytes:
    """(H, W) depth in metres as a 16-bit PNG of ``scale_m`` units; 0 means no depth.

    Depth that is not finite, not positive or beyond the largest value the unit can hold (65535 units: a
    sensor's "no return" marker is often exactly there) is written as 0, never clipped into range."""
    depth = np.round(np.asarray(depth_m, dtype=np.float64) / scale_m)
    valid = np.isfinite(depth) & (depth > 0) & (depth < 65535)
    return _png(np.where(valid, depth, 0).astype(np.uint16))


def decode_depth(data: bytes, scale_m: float) -> np.ndarray:
    """(H, W) float32 depth in metres; 0 where there is none."""
    import cv2

    return _imdecode(data, cv2.IMREAD_UNCHANGED).astype(np.float32) * np.float32(scale_m)


def encode_frame(rgb: np.ndarray, quality: int) -> bytes:
    """An (H, W, 3) uint8 RGB frame as JPEG bytes."""
    import cv2

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [int(cv2.IMWRITE_JPEG_QUALITY), quality])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def decode_frame(data: bytes) -> np.ndarray:
    """JPEG bytes back to an (H, W, 3) uint8 RGB frame."""
    import cv2

    return cv2.cvtColor(_imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def resize_nearest(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """``image`` at (width, height) without mixing values (labels, depth, masks)."""
    import cv2

    if image.shape[1] == width and image.shape[0] == height:
        return image
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_NEAREST)


# --- numpy <-> Arrow -------------------------------------------------------------------------------------------


def column_array(table: pa.Table, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A fixed-size-list column as a float64 array of shape (rows, *shape)."""
    values = table.column(name).combine_chunks()
    while pa.types.is_fixed_size_list(values.type):
        values = values.flatten()
    return np.asarray(values.to_numpy(zero_copy_only=False), dtype=np.float64).reshape(len(table), *shape)


def fixed_list(values: np.ndarray, type_: pa.DataType) -> pa.Array:
    """Build a (nested) fixed-size-list Arrow array from a float array of matching trailing shape."""
    flat = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    array: pa.Array = pa.array(flat, type=pa.float64())
    sizes = []
    t = type_
    while pa.types.is_fixed_size_list(t):
        sizes.append(t.list_size)
        t = t.value_type
    for size in reversed(sizes):
        array = pa.FixedSizeListArray.from_arrays(array, size)
    return array.cast(type_)


def with_confidence(table: pa.Table, sigma_deg: np.ndarray, confidence: np.ndarray, cue: list[str]) -> pa.Table:
    """A ``TRAJECTORY_SCHEMA`` table with the anchor's per-frame confidence (``ANCHOR_TRAJECTORY_SCHEMA``)."""
    columns = [
        *table.columns,
        pa.array(np.asarray(sigma_deg, dtype=np.float64)),
        pa.array(np.asarray(confidence, dtype=np.float64)),
        pa.array(cue, pa.string()),
    ]
    return pa.Table.from_arrays(columns, schema=ANCHOR_TRAJECTORY_SCHEMA)


def trajectory_table(frame_index, source_frame_index, timestamp_s, quat_xyzw, t_xyz_m, valid) -> pa.Table:
    return pa.Table.from_arrays(
        [
            pa.array(np.asarray(frame_index, dtype=np.int32)),
            pa.array(np.asarray(source_frame_index, dtype=np.int32)),
            pa.array(np.asarray(timestamp_s, dtype=np.float64)),
            fixed_list(quat_xyzw, QUAT),
            fixed_list(t_xyz_m, VEC3),
            pa.array(np.asarray(valid, dtype=bool)),
        ],
        schema=TRAJECTORY_SCHEMA,
    )
