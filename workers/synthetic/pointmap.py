"""Synthetic point maps: ground-truth depth under the estimated mask, with reconstruction-like errors.

Defaults, and what they stand for:
- ``depth_noise = 0.01``: 1 % multiplicative depth noise per pixel, the order of the depth error
  (AbsRel) that feed-forward multi-view models such as VGGT report on indoor benchmarks;
- ``scale_range = (0.7, 1.4)``: one unknown scale per video, log-uniform, because monocular
  reconstructions are metric only up to a global factor (the paper evaluates translation after
  Umeyama scale alignment for that reason);
- ``hole_fraction = 0.05``: pixels without a depth estimate, in blobs, as at specular or thin parts.
Points come from the mask stage's (noisy) mask, so mask errors leak background and hand points
into the object cloud, as in the real pipeline. Camera poses are the ground truth relative to the
first frame, with their translation scaled like the points.
"""

from __future__ import annotations

import os
from typing import Literal

import numpy as np
import pyarrow.parquet as pq
from pydantic import Field
from scipy.spatial.transform import Rotation

from pipeline.corpus import VideoItem
from pipeline.stage import StageParams
from pipeline.store import ArtifactDir
from workers.datasets.gt_corpus import decode_depth_png
from workers.synthetic.ground_truth import decoded_frames, gt_dir_for, read_gt_images, resize_nearest, video_rng
from workers.tables import column_array


class SyntheticPointmapParams(StageParams):
    name: Literal["synthetic"] = "synthetic"
    gt_root: str | None = Field(None, description="ground-truth folder (default: gt/ beside the corpus's videos/)")
    seed: int = 0
    depth_noise: float = Field(0.01, ge=0, description="per-pixel multiplicative depth noise (standard deviation)")
    scale_range: tuple[float, float] = Field((0.7, 1.4), description="per-video unknown scale, log-uniform in this range")
    hole_fraction: float = Field(0.05, ge=0, lt=1, description="fraction of pixels without depth, in blobs")


def backproject(depth: np.ndarray, mask: np.ndarray, intrinsics: tuple[float, float, float, float]) -> np.ndarray:
    """(N, 3) camera-frame points of the pixels where ``mask`` is set and depth is positive."""
    fx, fy, cx, cy = intrinsics
    ys, xs = np.nonzero(mask & (depth > 0))
    z = depth[ys, xs].astype(np.float64)
    return np.stack([(xs - cx) * z / fx, (ys - cy) * z / fy, z], axis=1)


class SyntheticPointmap:
    def __init__(self, params: SyntheticPointmapParams):
        self.params = params

    def depth_file(self, video: VideoItem) -> str:
        """The depth.parquet to read: the ground truth's."""
        return os.path.join(gt_dir_for(video, self.params.gt_root, "stages.pointmap.backend.gt_root"), "depth.parquet")

    def run(self, video: VideoItem, decoded: ArtifactDir, masks: ArtifactDir):
        from stages.mask import decode_mask

        p = self.params
        depth_path = self.depth_file(video)
        frames = decoded_frames(decoded)
        rng = video_rng(p.seed, video.video_id, "pointmap")
        low, high = p.scale_range
        scale = float(np.exp(rng.uniform(np.log(low), np.log(high))))
        depth_table = pq.read_table(depth_path, columns=["depth_scale_m"])
        depth_scale = float(depth_table.column("depth_scale_m")[0].as_py())
        mask_pngs = masks.read_table("masks.parquet", columns=["mask_png"]).column("mask_png").to_pylist()
        points, confidence = [], []
        blobs = read_gt_images(os.path.dirname(depth_path), os.path.basename(depth_path), "depth_png", frames.source_frame_index)
        for blob, mask_png in zip(blobs, mask_pngs):
            depth = resize_nearest(decode_depth_png(blob, depth_scale), frames.width, frames.height)
            mask = decode_mask(mask_png)
            if mask is None:
                points.append(np.zeros((0, 3)))
                confidence.append(0.0)
                continue
            holes = rng.uniform(size=(max(1, frames.height // 8), max(1, frames.width // 8))) < p.hole_fraction
            holes = resize_nearest(holes.astype(np.uint8), frames.width, frames.height) > 0
            noisy = depth * (1.0 + p.depth_noise * rng.standard_normal(depth.shape))
            cloud = backproject(np.where(holes, 0.0, noisy), mask, frames.intrinsics) * scale
            points.append(cloud)
            confidence.append(float(np.clip(1.0 - p.hole_fraction - 10 * p.depth_noise, 0.0, 1.0)))
        cam_quat, cam_t, cam_valid = self.camera_poses(os.path.dirname(depth_path), frames, len(points), scale)
        return frames.frame_index, points, confidence, cam_quat, cam_t, cam_valid

    def camera_poses(self, gt_dir: str, frames, count: int, scale: float):
        """T_cam0_cam per frame from the ground truth's camera poses, translation scaled like the points."""
        poses = pq.read_table(os.path.join(gt_dir, "object_pose.parquet"))
        if "cam_quat_xyzw" not in poses.column_names:
            return np.tile([0.0, 0.0, 0.0, 1.0], (count, 1)), np.zeros((count, 3)), np.zeros(count, bool)
        world_cam_r = Rotation.from_quat(column_array(poses, "cam_quat_xyzw", (4,))[frames.source_frame_index])
        world_cam_t = column_array(poses, "cam_t_xyz_m", (3,))[frames.source_frame_index]
        first_r, first_t = world_cam_r[0], world_cam_t[0]
        cam_quat = (first_r.inv() * world_cam_r).as_quat()
        cam_t = first_r.inv().apply(world_cam_t - first_t) * scale
        return cam_quat, cam_t, np.ones(count, bool)
