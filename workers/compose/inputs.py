"""The per-video inputs of the network, gathered from the perception stages' artifacts.

Each frame contributes a square crop around the hand and the object (the union of the mask's
box and the detected joints, enlarged by ``margin``; the whole frame's centre square when
neither exists), the object mask in that crop, the 21 joints (crop-normalised pixels in
[-1, 1] and camera-frame metres), the object point cloud's centroid and spread, a fixed-size
sample of that cloud (centred on the centroid, in units of the spread: scale-free, as monocular
point maps are metric only up to a per-video scale), and whether the hand and the object were
observed at all, the whole frames in grey for the flow object cue, and the support plane with the camera's
motion for the rolling cue (``workers.geometry.rolling``). Crops follow the hand because the paper's
224 x 224 centre crop assumes curated, centred clips; internet video is not.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial.transform import Rotation

from workers.compose.object_cue import GreyFrames
from workers.geometry.camera import Intrinsics
from workers.geometry.rolling import tops_and_widths
from workers.tracks import Frames, HandTrack, MaskTrack, PointTrack


@dataclass
class VideoInputs:
    frame_index: np.ndarray  # (T,) int
    source_frame_index: np.ndarray  # (T,) int
    timestamp_s: np.ndarray  # (T,)
    crops: np.ndarray  # (T, S, S, 3) uint8 RGB
    mask_crops: np.ndarray  # (T, S, S) float32 in {0, 1}
    mask_area: np.ndarray  # (T,) mask pixels in the frame, 0 where no mask
    joints_px: np.ndarray  # (T, 21, 2) frame pixels, 0 where no hand
    joints_uv: np.ndarray  # (T, 21, 2) crop-normalised, 0 where no hand
    joints_cam: np.ndarray  # (T, 21, 3) metres, 0 where no hand
    hand_ok: np.ndarray  # (T,) bool
    centroid: np.ndarray  # (T, 3), NaN where no object points
    spread: np.ndarray  # (T,)
    obj_ok: np.ndarray  # (T,) bool
    points: list[np.ndarray]  # per frame (K, 3) float32
    object_cloud: (
        np.ndarray
    )  # (T, C, 3) float32 sample of the cloud, centred, in units of the spread; 0 where no object
    intrinsics: Intrinsics
    width: int
    height: int
    grey: GreyFrames  # the whole frames in grey, for the flow object cue
    support_plane: np.ndarray  # (T, 4) n . x = d, n facing the camera; NaN where none
    camera_rotations: np.ndarray  # (T, 3, 3) T_cam0_cam's rotation (the identity where the camera is taken as still)
    camera_translations: np.ndarray  # (T, 3)

    def __len__(self) -> int:
        return len(self.frame_index)

    @cached_property
    def plane_tops(self) -> tuple[np.ndarray, np.ndarray]:
        """(T,) each frame's cloud top above the support plane and its half-width across the view
        (``workers.geometry.rolling.tops_and_widths``), computed once for every reader of the rolling cue."""
        return tops_and_widths(self.points, self.support_plane)


def crop_box(
    mask_box: np.ndarray | None, joints_px: np.ndarray | None, width: int, height: int, margin: float
) -> tuple[float, float, float]:
    """(centre x, centre y, side) of the square crop around the mask box and the joints, in pixels."""
    corners = []
    if mask_box is not None:
        corners.append(mask_box.reshape(2, 2).astype(np.float64))
    if joints_px is not None:
        corners.append(np.stack([joints_px.min(axis=0), joints_px.max(axis=0)]))
    if not corners:
        return width / 2.0, height / 2.0, float(min(width, height))
    stacked = np.concatenate(corners)
    low, high = stacked.min(axis=0), stacked.max(axis=0)
    centre = (low + high) / 2.0
    side = max(float((high - low).max()) * margin, 0.2 * min(width, height))
    return float(centre[0]), float(centre[1]), side


def crop_affine(box: tuple[float, float, float], size: int) -> np.ndarray:
    """The 2 x 3 affine map from frame pixels to crop pixels."""
    cx, cy, side = box
    scale = size / side
    return np.array([[scale, 0.0, size / 2.0 - scale * cx], [0.0, scale, size / 2.0 - scale * cy]])


def object_clouds(
    points: list[np.ndarray], centroid: np.ndarray, spread: np.ndarray, obj_ok: np.ndarray, count: int
) -> np.ndarray:
    """(T, count, 3): per frame ``count`` points of the object cloud (a seeded subset, repeated when the
    cloud is smaller), centred on the centroid and divided by the spread; zeros without an object."""
    import zlib

    out = np.zeros((len(points), count, 3), np.float32)
    for i, cloud in enumerate(points):
        if obj_ok[i] and len(cloud):
            rng = np.random.default_rng([zlib.crc32(b"cloud"), i])
            pick = rng.choice(len(cloud), count, replace=len(cloud) < count)
            out[i] = (cloud[pick] - centroid[i]) / spread[i]
    return out


def build_inputs(
    frames: Frames,
    masks: MaskTrack,
    points: PointTrack,
    hands: HandTrack,
    crop_size: int,
    margin: float = 1.3,
    min_object_points: int = 30,
    cloud_points: int = 128,
) -> VideoInputs:
    """The network's inputs for one video from the perception stages' tracks (one row per decoded frame each)."""
    import cv2

    count = len(frames)
    for name, track in (("masks", masks), ("points", points), ("hands", hands)):
        if len(track) != count:
            raise ValueError(f"{name} has {len(track)} rows for {count} decoded frames")
    width, height = frames.width, frames.height
    boxes = masks.boxes()
    hand_ok = (
        hands.detected & np.isfinite(hands.joints_px).all(axis=(1, 2)) & np.isfinite(hands.joints_cam).all(axis=(1, 2))
    )

    crops = np.zeros((count, crop_size, crop_size, 3), np.uint8)
    mask_crops = np.zeros((count, crop_size, crop_size), np.float32)
    joints_uv = np.zeros((count, hands.joints_px.shape[1], 2))
    for i in range(count):
        mask = masks.masks[i]
        box = crop_box(
            boxes[i] if mask is not None else None, hands.joints_px[i] if hand_ok[i] else None, width, height, margin
        )
        affine = crop_affine(box, crop_size)
        crops[i] = cv2.warpAffine(
            frames.image(i), affine, (crop_size, crop_size), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_CONSTANT
        )
        if mask is not None:
            mask_crops[i] = cv2.warpAffine(
                mask.astype(np.float32), affine, (crop_size, crop_size), flags=cv2.INTER_LINEAR
            )
        if hand_ok[i]:
            uv = hands.joints_px[i] @ affine[:, :2].T + affine[:, 2]
            joints_uv[i] = uv / (crop_size / 2.0) - 1.0

    clouds = [np.asarray(c, np.float32).reshape(-1, 3) for c in points.points]
    tracked = bool(points.cam_pose_valid.all())  # as the anchor's world trajectory: all poses or a still camera
    camera_rotations = (
        Rotation.from_quat(points.cam_quat_xyzw).as_matrix() if tracked else np.tile(np.eye(3), (count, 1, 1))
    )
    num_points = np.array([len(c) for c in clouds])
    obj_ok = (num_points >= min_object_points) & np.isfinite(points.centroid).all(axis=1) & (points.spread > 0)
    return VideoInputs(
        frame_index=frames.frame_index,
        source_frame_index=frames.source_frame_index,
        timestamp_s=frames.timestamp_s,
        crops=crops,
        mask_crops=mask_crops,
        mask_area=np.array([0 if m is None else int(m.sum()) for m in masks.masks]),
        joints_px=np.where(hand_ok[:, None, None], np.nan_to_num(hands.joints_px), 0.0),
        joints_uv=joints_uv,
        joints_cam=np.where(hand_ok[:, None, None], np.nan_to_num(hands.joints_cam), 0.0),
        hand_ok=hand_ok,
        centroid=points.centroid,
        spread=points.spread,
        obj_ok=obj_ok,
        points=clouds,
        object_cloud=object_clouds(clouds, points.centroid, points.spread, obj_ok, cloud_points),
        intrinsics=frames.intrinsics,
        width=width,
        height=height,
        grey=GreyFrames(frames.image, frames.intrinsics),
        support_plane=points.support_plane,
        camera_rotations=camera_rotations,
        camera_translations=points.cam_t_xyz_m if tracked else np.zeros((count, 3)),
    )
