"""The typed per-video data that stages hand to backends and libraries, and get back from them.

Stages read artifacts into these and write these into artifacts; backends and libraries see only
these, never the store. Arrays carry one row per decoded frame, in frame order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from itertools import pairwise

import numpy as np

from workers.geometry.camera import Intrinsics
from workers.geometry.hand import NUM_JOINTS

IDENTITY_XYZW = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Frames:
    """A decoded video: frame numbering, sizes, intrinsics, and the pixels, decoded on first use."""

    frame_index: np.ndarray  # (T,) int, 0..T-1
    source_frame_index: np.ndarray  # (T,) int, the frame's ordinal in the source video
    timestamp_s: np.ndarray  # (T,)
    width: int
    height: int
    source_width: int
    source_height: int
    intrinsics: Intrinsics  # pixels of the stored frames
    intrinsics_source: str  # "manifest" or "default_hfov"
    load_jpegs: Callable[[], list[bytes]]

    def __len__(self) -> int:
        return len(self.frame_index)

    @cached_property
    def jpegs(self) -> list[bytes]:
        return self.load_jpegs()

    @cached_property
    def images(self) -> list[np.ndarray]:
        """Every frame as (H, W, 3) uint8 RGB."""
        from workers.formats import decode_frame

        return [decode_frame(data) for data in self.jpegs]

    def image(self, k: int) -> np.ndarray:
        """Frame ``k`` as (H, W, 3) uint8 RGB (decodes only that frame unless all are decoded already)."""
        from workers.formats import decode_frame

        return self.__dict__["images"][k] if "images" in self.__dict__ else decode_frame(self.jpegs[k])


@dataclass(frozen=True)
class HandDetection:
    """One hand in one frame."""

    joints_px: np.ndarray  # (21, 2)
    joints_cam: np.ndarray  # (21, 3) metres, camera frame
    handedness: str
    score: float


@dataclass(frozen=True)
class HandTrack:
    """The hand over a video; frames without a hand are marked, their joints NaN (never invented)."""

    detected: np.ndarray  # (T,) bool
    joints_px: np.ndarray  # (T, 21, 2)
    joints_cam: np.ndarray  # (T, 21, 3) metres
    handedness: list[str]  # (T,)
    score: np.ndarray  # (T,)

    def __len__(self) -> int:
        return len(self.detected)

    @classmethod
    def from_detections(cls, hands: list[HandDetection | None]) -> HandTrack:
        count = len(hands)
        pixels = np.full((count, NUM_JOINTS, 2), np.nan)
        joints = np.full((count, NUM_JOINTS, 3), np.nan)
        detected = np.zeros(count, bool)
        handedness, score = [""] * count, np.zeros(count)
        for i, hand in enumerate(hands):
            if hand is not None:
                pixels[i], joints[i], detected[i] = hand.joints_px, hand.joints_cam, True
                handedness[i], score[i] = hand.handedness, hand.score
        return cls(detected, pixels, joints, handedness, score)

    def bridged(self, max_gap: int) -> HandTrack:
        """The track with gaps of at most ``max_gap`` frames between two detections filled by linear
        interpolation of the joints (marked detected, score 0): a hand is not gone because a detector
        missed it for a frame. Longer gaps, and frames before the first or after the last detection, stay."""
        seen = np.flatnonzero(self.detected & np.isfinite(self.joints_px).all(axis=(1, 2)))
        detected, pixels, joints = self.detected.copy(), self.joints_px.copy(), self.joints_cam.copy()
        handedness, score = list(self.handedness), self.score.copy()
        for a, b in pairwise(seen):
            if 1 < b - a <= max_gap + 1:
                for k in range(a + 1, b):
                    w = (k - a) / (b - a)
                    pixels[k] = (1 - w) * self.joints_px[a] + w * self.joints_px[b]
                    joints[k] = (1 - w) * self.joints_cam[a] + w * self.joints_cam[b]
                    detected[k], handedness[k], score[k] = True, self.handedness[a], 0.0
        return HandTrack(detected, pixels, joints, handedness, score)

    def joints_px_at(self, k: int) -> np.ndarray | None:
        """(21, 2) image joints of frame ``k``, or None without a usable hand there."""
        if not self.detected[k] or not np.isfinite(self.joints_px[k]).all():
            return None
        return self.joints_px[k]


@dataclass(frozen=True)
class MaskTrack:
    """The object's mask per frame (None: no mask) and how confident the backend is in it."""

    masks: list[np.ndarray | None]  # (H, W) bool each
    scores: np.ndarray  # (T,)

    def __len__(self) -> int:
        return len(self.masks)

    @classmethod
    def empty(cls, count: int) -> MaskTrack:
        return cls([None] * count, np.zeros(count))

    def boxes(self) -> np.ndarray:
        """(T, 4) ``x0, y0, x1, y1`` pixel boxes (inclusive-exclusive), zeros where there is no mask."""
        out = np.zeros((len(self.masks), 4), np.int64)
        for k, mask in enumerate(self.masks):
            if mask is not None and mask.any():
                ys, xs = np.nonzero(mask)
                out[k] = xs.min(), ys.min(), xs.max() + 1, ys.max() + 1
        return out


@dataclass(frozen=True)
class PointTrack:
    """The object's 3D points per frame (camera frame) with their centroid and spread, the camera's
    pose relative to the first frame where the backend estimates camera motion, and the support plane
    (the table) where the backend sees the whole frame's depth."""

    points: list[np.ndarray]  # (N_i, 3) each, metres up to the backend's scale
    centroid: np.ndarray  # (T, 3), NaN for an empty cloud
    spread: np.ndarray  # (T,) RMS distance to the centroid, NaN for an empty cloud
    confidence: np.ndarray  # (T,)
    cam_quat_xyzw: np.ndarray  # (T, 4) T_cam0_cam
    cam_t_xyz_m: np.ndarray  # (T, 3)
    cam_pose_valid: np.ndarray  # (T,) bool
    support_plane: np.ndarray  # (T, 4) n_x, n_y, n_z, d: n . x = d, n facing the camera; NaN where none

    def __len__(self) -> int:
        return len(self.points)

    @classmethod
    def from_clouds(
        cls,
        points: list[np.ndarray],
        confidence,
        cam_quat_xyzw=None,
        cam_t_xyz_m=None,
        cam_pose_valid=None,
        support_plane=None,
    ) -> PointTrack:
        """Centroids and spreads computed from the clouds (in float64); no camera poses: a static camera; no
        ``support_plane`` (T, 4): none seen."""
        count = len(points)
        centroid = np.full((count, 3), np.nan)
        spread = np.full(count, np.nan)
        for k, cloud in enumerate(points):
            if len(cloud):
                centroid[k] = cloud.mean(axis=0)
                spread[k] = float(np.sqrt(((cloud - centroid[k]) ** 2).sum(axis=1).mean()))
        static = cam_pose_valid is None
        return cls(
            points=points,
            centroid=centroid,
            spread=spread,
            confidence=np.asarray(confidence, np.float64),
            cam_quat_xyzw=np.tile(IDENTITY_XYZW, (count, 1)) if static else np.asarray(cam_quat_xyzw, np.float64),
            cam_t_xyz_m=np.zeros((count, 3)) if static else np.asarray(cam_t_xyz_m, np.float64),
            cam_pose_valid=np.zeros(count, bool) if static else np.asarray(cam_pose_valid, bool),
            support_plane=(
                np.full((count, 4), np.nan) if support_plane is None else np.asarray(support_plane, np.float64)
            ),
        )
