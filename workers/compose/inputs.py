"""The per-video inputs of the network, gathered from the perception stages' artifacts.

Each frame contributes a square crop around the hand and the object (the union of the mask's
box and the detected joints, enlarged by ``margin``; the whole frame's centre square when
neither exists), the object mask in that crop, the 21 joints (crop-normalised pixels in
[-1, 1] and camera-frame metres), the object point cloud's centroid and spread, a fixed-size
sample of that cloud (centred on the centroid, in units of the spread: scale-free, as monocular
point maps are metric only up to a per-video scale), and whether the hand and the object were
observed at all. Crops follow the hand because the paper's
224 x 224 centre crop assumes curated, centred clips; internet video is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.store import ArtifactDir
from workers.tables import NUM_JOINTS, column_array


@dataclass
class VideoInputs:
    frame_index: np.ndarray  # (T,) int
    source_frame_index: np.ndarray  # (T,) int
    timestamp_s: np.ndarray  # (T,)
    crops: np.ndarray  # (T, S, S, 3) uint8 RGB
    mask_crops: np.ndarray  # (T, S, S) float32 in {0, 1}
    joints_uv: np.ndarray  # (T, 21, 2) crop-normalised, 0 where no hand
    joints_cam: np.ndarray  # (T, 21, 3) metres, 0 where no hand
    hand_ok: np.ndarray  # (T,) bool
    centroid: np.ndarray  # (T, 3), NaN where no object points
    spread: np.ndarray  # (T,)
    obj_ok: np.ndarray  # (T,) bool
    points: list[np.ndarray]  # per frame (K, 3) float32
    object_cloud: np.ndarray  # (T, C, 3) float32 sample of the cloud, centred, in units of the spread; 0 where no object
    intrinsics: tuple[float, float, float, float]
    width: int
    height: int

    def __len__(self) -> int:
        return len(self.frame_index)


def crop_box(mask_box: np.ndarray | None, joints_px: np.ndarray | None, width: int, height: int, margin: float) -> tuple[float, float, float]:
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


def object_clouds(points: list[np.ndarray], centroid: np.ndarray, spread: np.ndarray, obj_ok: np.ndarray, count: int) -> np.ndarray:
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


def gather_inputs(decoded: ArtifactDir, masks: ArtifactDir, points: ArtifactDir, hands: ArtifactDir,
                  crop_size: int, margin: float = 1.3, min_object_points: int = 30, cloud_points: int = 128) -> VideoInputs:
    import cv2

    from stages.decode import read_frames_rgb
    from stages.mask import decode_mask

    frames = decoded.read_table("frames.parquet", columns=["frame_index", "source_frame_index", "timestamp_s"])
    meta = decoded.read_table("video.parquet").to_pylist()[0]
    width, height = int(meta["width"]), int(meta["height"])
    mask_table = masks.read_table("masks.parquet")
    point_table = points.read_table("points.parquet")
    hand_table = hands.read_table("hands.parquet")
    count = len(frames)
    for name, table in (("masks", mask_table), ("points", point_table), ("hands", hand_table)):
        if len(table) != count:
            raise ValueError(f"{name} has {len(table)} rows for {count} decoded frames")

    images = read_frames_rgb(decoded)
    mask_pngs = mask_table.column("mask_png").to_pylist()
    boxes = column_array(mask_table, "bbox_xyxy", (4,))
    detected = hand_table.column("detected").to_numpy(zero_copy_only=False).astype(bool)
    joints_px = column_array(hand_table, "joints_px", (NUM_JOINTS, 2))
    joints_cam = column_array(hand_table, "joints_cam_m", (NUM_JOINTS, 3))
    hand_ok = detected & np.isfinite(joints_px).all(axis=(1, 2)) & np.isfinite(joints_cam).all(axis=(1, 2))

    crops = np.zeros((count, crop_size, crop_size, 3), np.uint8)
    mask_crops = np.zeros((count, crop_size, crop_size), np.float32)
    joints_uv = np.zeros((count, NUM_JOINTS, 2))
    for i in range(count):
        mask = decode_mask(mask_pngs[i])
        box = crop_box(boxes[i] if mask is not None else None, joints_px[i] if hand_ok[i] else None, width, height, margin)
        affine = crop_affine(box, crop_size)
        crops[i] = cv2.warpAffine(images[i], affine, (crop_size, crop_size), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_CONSTANT)
        if mask is not None:
            mask_crops[i] = cv2.warpAffine(mask.astype(np.float32), affine, (crop_size, crop_size), flags=cv2.INTER_LINEAR)
        if hand_ok[i]:
            uv = joints_px[i] @ affine[:, :2].T + affine[:, 2]
            joints_uv[i] = uv / (crop_size / 2.0) - 1.0

    clouds = [np.asarray(c, np.float32).reshape(-1, 3) for c in point_table.column("points_xyz_m").to_pylist()]
    centroid = column_array(point_table, "centroid_xyz_m", (3,))
    spread = point_table.column("spread_m").to_numpy(zero_copy_only=False).astype(np.float64)
    num_points = point_table.column("num_points").to_numpy()
    obj_ok = (num_points >= min_object_points) & np.isfinite(centroid).all(axis=1) & (spread > 0)
    return VideoInputs(
        frame_index=frames.column("frame_index").to_numpy(),
        source_frame_index=frames.column("source_frame_index").to_numpy(),
        timestamp_s=frames.column("timestamp_s").to_numpy(),
        crops=crops, mask_crops=mask_crops, joints_uv=joints_uv,
        joints_cam=np.where(hand_ok[:, None, None], np.nan_to_num(joints_cam), 0.0), hand_ok=hand_ok,
        centroid=centroid, spread=spread, obj_ok=obj_ok, points=clouds,
        object_cloud=object_clouds(clouds, centroid, spread, obj_ok, cloud_points),
        intrinsics=(float(meta["fx"]), float(meta["fy"]), float(meta["cx"]), float(meta["cy"])), width=width, height=height,
    )
