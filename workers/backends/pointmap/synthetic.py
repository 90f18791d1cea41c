"""pointmap ``synthetic``: the ground truth's depth (``rgbd`` on it) with reconstruction-like errors.

Defaults, and what they stand for:
- ``depth_noise = 0.01``: 1 % multiplicative depth noise per pixel, the order of the depth error
  (AbsRel) that feed-forward multi-view models such as VGGT report on indoor benchmarks;
- ``scale_range = (0.7, 1.4)``: one unknown scale per video, log-uniform, because monocular
  reconstructions are metric only up to a global factor (the paper evaluates translation after
  Umeyama scale alignment for that reason);
- ``hole_fraction = 0.05``: pixels without a depth estimate, in blobs, as at specular or thin parts.
Points come from the mask stage's (noisy) mask, so mask errors leak background and hand points
into the object cloud, as in the real pipeline. Camera poses are the ground truth relative to the
first frame, with their translation scaled like the points. The support plane is fitted to the same noisy,
scaled depth away from the mask.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field
from scipy.spatial.transform import Rotation

from pipeline.corpus import VideoItem
from workers.backends import BackendParams
from workers.backends.pointmap import rgbd
from workers.datasets.gt_corpus import GroundTruth
from workers.formats import decode_depth, resize_nearest
from workers.geometry.camera import backproject
from workers.geometry.support_plane import support_plane
from workers.seeding import video_rng
from workers.tracks import IDENTITY_XYZW, Frames, HandTrack, MaskTrack, PointTrack


class Params(BackendParams):
    name: Literal["synthetic"] = "synthetic"
    side_inputs: ClassVar[tuple[str, ...]] = ("gt_uri",)
    seed: int = Field(0, description="seed of the simulated errors (with the video id)")
    depth_noise: float = Field(0.01, ge=0, description="per-pixel multiplicative depth noise (standard deviation)")
    scale_range: tuple[float, float] = Field(
        (0.7, 1.4), description="per-video unknown scale, log-uniform in this range"
    )
    hole_fraction: float = Field(0.05, ge=0, lt=1, description="fraction of pixels without depth, in blobs")


class Backend(rgbd.Backend):
    params: Params

    def depths(self, video: VideoItem, frames: Frames) -> Iterable[np.ndarray]:
        pngs, scale = GroundTruth.of(video, "pointmap backend 'synthetic'").depth_at(frames.source_frame_index)
        return (resize_nearest(decode_depth(png, scale), frames.width, frames.height) for png in pngs)

    def reconstruct(self, video: VideoItem, frames: Frames, masks: MaskTrack, hands: HandTrack) -> PointTrack:
        p = self.params
        rng = video_rng(p.seed, video.video_id, "pointmap")
        low, high = p.scale_range
        scale = float(np.exp(rng.uniform(np.log(low), np.log(high))))
        plane_rng = video_rng(p.seed, video.video_id, "support-plane")
        points, confidence, planes = [], [], []
        for depth, mask in zip(self.depths(video, frames), masks.masks):
            if mask is None:
                points.append(np.zeros((0, 3)))
                confidence.append(0.0)
                planes.append(support_plane(depth * scale, frames.intrinsics, None, plane_rng))
                continue
            holes = rng.uniform(size=(max(1, frames.height // 8), max(1, frames.width // 8))) < p.hole_fraction
            holes = resize_nearest(holes.astype(np.uint8), frames.width, frames.height) > 0
            noisy = np.where(holes, 0.0, depth * (1.0 + p.depth_noise * rng.standard_normal(depth.shape)))
            points.append(backproject(noisy, mask, frames.intrinsics) * scale)
            confidence.append(float(np.clip(1.0 - p.hole_fraction - 10 * p.depth_noise, 0.0, 1.0)))
            planes.append(support_plane(noisy * scale, frames.intrinsics, mask, plane_rng))
        cam_quat, cam_t, cam_valid = self.camera_poses(video, frames, scale)
        return PointTrack.from_clouds(points, confidence, cam_quat, cam_t, cam_valid, planes)

    def camera_poses(self, video: VideoItem, frames: Frames, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """T_cam0_cam per frame from the ground truth's camera poses, translation scaled like the points."""
        count = len(frames)
        poses = GroundTruth.of(video, "pointmap backend 'synthetic'").camera_poses_at(frames.source_frame_index)
        if poses is None:
            return np.tile(IDENTITY_XYZW, (count, 1)), np.zeros((count, 3)), np.zeros(count, bool)
        world_cam_r, world_cam_t = Rotation.from_quat(poses[0]), poses[1]
        first_r, first_t = world_cam_r[0], world_cam_t[0]
        return (
            (first_r.inv() * world_cam_r).as_quat(),
            first_r.inv().apply(world_cam_t - first_t) * scale,
            np.ones(count, bool),
        )
