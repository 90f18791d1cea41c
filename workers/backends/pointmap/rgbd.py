"""pointmap ``rgbd``: the capture's depth (the manifest's ``depth_uri``, ``workers.backends.captured_depth``)
back-projected under the mask. Exact and metric where depth exists. Each frame's support plane is fitted to
the depth away from the mask (``workers.geometry.support_plane``).

The camera's motion comes from the still scene around the object (``workers.geometry.odometry``: corners
away from the object's mask and the hand, tracked and lifted with the depth): a hand-held or head-mounted
camera's motion is then not taken for the object's. Where a frame cannot be solved (a scene without
texture where there is depth) or the predicted error is too large (``OdometryParams.max_sigma_deg``), the
poses are marked invalid and the camera is taken as still, as with ``camera_motion: false``; the anchor
stage's ``anchor.json`` says which (``camera_poses``).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Literal

import numpy as np
from pydantic import Field
from scipy.spatial.transform import Rotation

from pipeline.corpus import VideoItem
from workers.backends import BackendParams
from workers.backends.captured_depth import captured_depths
from workers.geometry.camera import backproject
from workers.geometry.odometry import MOVING_MARGIN_PX, moving_region, rgbd_odometry
from workers.geometry.support_plane import support_plane
from workers.seeding import video_rng
from workers.tracks import Frames, HandTrack, MaskTrack, PointTrack


class Params(BackendParams):
    name: Literal["rgbd"] = "rgbd"
    camera_motion: bool = Field(
        True, description="estimate the camera's motion from the still scene (false: the camera is taken as still)"
    )


class Backend:
    def __init__(self, params: Params):
        self.params = params

    def depths(self, video: VideoItem, frames: Frames) -> Iterable[np.ndarray]:
        """Per decoded frame (H, W) depth in metres at the decoded size (0: none)."""
        return captured_depths(video, frames, "stages.pointmap.backend")

    def reconstruct(self, video: VideoItem, frames: Frames, masks: MaskTrack, hands: HandTrack) -> PointTrack:
        points: list[np.ndarray] = []
        confidence: list[float] = []
        planes: list[np.ndarray] = []
        rng = video_rng(0, video.video_id, "support-plane")

        def depths_backprojected() -> Iterator[np.ndarray]:
            for depth, mask in zip(self.depths(video, frames), masks.masks):
                points.append(np.zeros((0, 3)) if mask is None else backproject(depth, mask, frames.intrinsics))
                confidence.append(0.0 if mask is None else 1.0)
                planes.append(support_plane(depth, frames.intrinsics, mask, rng))
                yield depth

        if not self.params.camera_motion:
            for _ in depths_backprojected():
                pass
            return PointTrack.from_clouds(points, confidence, support_plane=planes)
        margin = MOVING_MARGIN_PX * frames.width / 640
        moving = (
            moving_region((frames.height, frames.width), mask, hands.joints_px_at(k), margin)
            for k, mask in enumerate(masks.masks)
        )
        motion = rgbd_odometry(frames.images, depths_backprojected(), moving, frames.intrinsics)
        if not motion.solved:
            return PointTrack.from_clouds(points, confidence, support_plane=planes)
        return PointTrack.from_clouds(
            points,
            confidence,
            Rotation.from_matrix(motion.rotations).as_quat(),
            motion.translations,
            np.ones(len(frames), bool),
            planes,
        )
