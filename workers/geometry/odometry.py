"""RGB-D odometry: the camera's motion from the still scene around the object, for captures with depth.

A hand-held or head-mounted RGB-D camera moves; without its motion the object's camera-frame trajectory
carries the camera's, and the robot would replay both. This is keyframe KLT odometry:

1. on a keyframe, corners (``cv2.goodFeaturesToTrack``) are picked where there is depth and away from the
   held object and the hand (``moving_region``); their 3D points in the keyframe's camera are kept;
2. each later frame tracks them from the previous frame by pyramidal Lucas-Kanade, kept only where
   tracking back lands where it started and off that frame's object and hand, and lifts them with its
   own depth (bilinear: a plane seen at a grazing angle changes depth fast from pixel to pixel);
3. the rigid motion from the keyframe is RANSAC over three-point Kabsch fits (the moving hand and other
   movers are its outliers), refitted on the inliers;
4. when fewer than ``min_tracked`` inliers (or half the keyframe's corners) remain, the frame becomes the
   next keyframe, chained to the last one; so drift grows only from keyframe to keyframe.

Poses are ``T_cam0_cam`` (the project's convention for ``points.parquet``): a point p in frame k's
camera is ``R p + t`` in frame 0's. Each fit's rotation error is predicted from its inliers' residuals
and spread and summed along the keyframe chain; a frame that cannot be solved, or a predicted error
beyond ``max_sigma_deg`` (a scene with few corners, re-keyed on nearly every frame), makes the whole
clip's camera unknown rather than a guess.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from workers.geometry.alignment import umeyama
from workers.geometry.camera import backproject_pixels, project

MOVING_MARGIN_PX = 15.0
"""The object's mask and the hand's outline are grown by this (at 640 pixels across) before the rest is
taken for the still scene."""


@dataclass(frozen=True)
class OdometryParams:
    corners: int = 400
    """Corners detected on a keyframe."""
    min_tracked: int = 30
    """A frame keeping fewer inliers than this (or under half of its keyframe's corners) becomes a keyframe."""
    min_inliers: int = 12
    """A frame solved with fewer inliers than this is not solved."""
    inlier_m: float = 0.01
    """RANSAC inlier distance in metres, plus ``inlier_share`` of the point's depth."""
    inlier_share: float = 0.01
    max_sigma_deg: float = 0.2
    """A clip whose predicted rotation error (``CameraMotion.sigma_deg``) is larger is not solved: on the
    synthetic selection clips the solved ones predict at most 0.1 degrees (true errors up to 0.7), those
    re-keyed on nearly every frame of a scene with few corners 0.47-0.68 (true errors 6-14)."""
    track_px: float = 1.5
    """A corner tracked forward and back must land this close to where it started."""
    hypotheses: int = 128
    """Three-point hypotheses per frame."""


@dataclass(frozen=True)
class CameraMotion:
    """Per frame ``T_cam0_cam``: rotations (T, 3, 3), translations (T, 3); ``solved``: every frame was solved
    and the predicted error is within ``max_sigma_deg``."""

    rotations: np.ndarray
    translations: np.ndarray
    solved: bool
    keyframes: int
    sigma_deg: float
    """The predicted rotation error (one standard deviation) of the worst frame: each fit's from its inliers'
    residuals and spread, summed along the chain of keyframes."""

    def between(self, k: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) taking a point in frame k's camera into frame j's: ``T_cam_j_cam0 T_cam0_cam_k``."""
        r_j = self.rotations[j].T
        return r_j @ self.rotations[k], r_j @ (self.translations[k] - self.translations[j])


def kabsch_batch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid fits of (N, k, 3) sources onto (N, k, 3) targets, all at once (``umeyama`` without scale, for
    RANSAC's hypotheses): (N, 3, 3) rotations and (N, 3) translations."""
    mean_s, mean_t = source.mean(axis=1), target.mean(axis=1)
    covariance = np.einsum("nki,nkj->nij", target - mean_t[:, None], source - mean_s[:, None])
    u, _, vt = np.linalg.svd(covariance)
    fix = np.ones((len(source), 3))
    fix[:, 2] = np.sign(np.linalg.det(u @ vt))
    rotations = np.einsum("nij,nj,njk->nik", u, fix, vt)
    return rotations, mean_t - np.einsum("nij,nj->ni", rotations, mean_s)


def rigid_ransac(
    source: np.ndarray, target: np.ndarray, params: OdometryParams, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The rigid motion (R, t) with ``target ~ R source + t`` that most correspondences agree with, refitted
    on them, and the inlier flags; None when fewer than ``min_inliers`` agree."""
    count = len(source)
    if count < max(3, params.min_inliers):
        return None
    tolerance = params.inlier_m + params.inlier_share * target[:, 2]
    picks = np.stack([rng.choice(count, 3, replace=False) for _ in range(params.hypotheses)])
    rotations, translations = kabsch_batch(source[picks], target[picks])
    residuals = np.linalg.norm(np.einsum("nij,kj->nki", rotations, source) + translations[:, None] - target, axis=2)
    votes = (residuals < tolerance).sum(axis=1)
    best = int(np.argmax(votes))
    inliers = residuals[best] < tolerance
    for _ in range(2):
        if inliers.sum() < params.min_inliers:
            return None
        _, rotation, translation = umeyama(source[inliers], target[inliers], with_scale=False)
        inliers = np.linalg.norm(source @ rotation.T + translation - target, axis=1) < tolerance
    if inliers.sum() < params.min_inliers:
        return None
    return rotation, translation, inliers


def rotation_variance(source: np.ndarray, target: np.ndarray, rotation: np.ndarray, translation: np.ndarray) -> float:
    """The variance (rad^2) of a rigid fit's rotation: the residuals' variance over the points' count and spread."""
    residual = target - (source @ rotation.T + translation)
    spread = float(((source - source.mean(axis=0)) ** 2).sum(axis=1).mean())
    return float((residual**2).sum(axis=1).mean()) / (len(source) * max(spread, 1e-12))


def depth_at(depth: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(N,) depth at sub-pixel positions, bilinear between the four pixels around each (a plane seen at a
    grazing angle changes depth by centimetres from one pixel to the next); 0 where one of them has no
    depth or they differ by more than a tenth (the position straddles an occluding edge)."""
    height, width = depth.shape
    x = np.clip(pixels[:, 0], 0, width - 1.001)
    y = np.clip(pixels[:, 1], 0, height - 1.001)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    corners = np.stack([depth[y0, x0], depth[y0, x0 + 1], depth[y0 + 1, x0], depth[y0 + 1, x0 + 1]], axis=1)
    value = (
        corners[:, 0] * (1 - fx) * (1 - fy)
        + corners[:, 1] * fx * (1 - fy)
        + corners[:, 2] * (1 - fx) * fy
        + corners[:, 3] * fx * fy
    )
    usable = (corners.min(axis=1) > 0) & (corners.max(axis=1) - corners.min(axis=1) <= 0.1 * corners.min(axis=1))
    return np.where(usable, value, 0.0)


def _mask_at(mask: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    height, width = mask.shape
    px = np.clip(np.round(pixels).astype(int), 0, [width - 1, height - 1])
    return mask[px[:, 1], px[:, 0]]


def moving_region(
    shape: tuple[int, int], object_mask: np.ndarray | None, joints_px: np.ndarray | None, margin_px: float
) -> np.ndarray:
    """(H, W) bool: the object's mask and the hand's outline (the hull of its image joints), grown by ``margin_px``."""
    import cv2

    region = np.zeros(shape, np.uint8)
    if object_mask is not None:
        region[object_mask] = 1
    if joints_px is not None and np.isfinite(joints_px).all():
        cv2.fillConvexPoly(region, cv2.convexHull(np.round(joints_px).astype(np.int32)), 1)
    grown = np.zeros(shape, bool)
    x, y, width, height = cv2.boundingRect(region)
    if not width:
        return grown
    radius = max(1, int(round(margin_px)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    rows = slice(max(0, y - radius), y + height + radius)  # nothing beyond the box grown by the radius is reached
    cols = slice(max(0, x - radius), x + width + radius)
    grown[rows, cols] = cv2.dilate(region[rows, cols], kernel) > 0
    return grown


def rgbd_odometry(
    images: Iterable[np.ndarray],
    depths: Iterable[np.ndarray],
    moving: Iterable[np.ndarray | None],
    intrinsics: tuple[float, float, float, float],
    params: OdometryParams = OdometryParams(),
    seed: int = 0,
) -> CameraMotion:
    """The camera's motion over a clip from its (H, W, 3) uint8 frames, (H, W) depths in metres (0: none)
    and per frame the pixels that may move (the held object and the hand: ``moving_region``), which are
    not taken for the still scene."""
    import cv2

    rng = np.random.default_rng(seed)
    rotations: list[np.ndarray] = []
    translations: list[np.ndarray] = []
    solved, keyframes = True, 0
    key_points = np.zeros((0, 3))
    key_pose = (np.eye(3), np.zeros(3))
    tracked = np.zeros((0, 2), np.float32)
    previous_gray: np.ndarray | None = None
    key_count = 0
    key_variance = variance = worst = 0.0
    lk = dict(winSize=(21, 21), maxLevel=3, criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))

    def new_keyframe(gray: np.ndarray, depth: np.ndarray, mask: np.ndarray | None, pose) -> None:
        nonlocal key_points, key_pose, tracked, keyframes, key_count
        allowed = depth > 0
        if mask is not None:
            allowed &= ~mask
        spacing = max(3, round(7 * max(depth.shape) / 640))
        found = cv2.goodFeaturesToTrack(gray, params.corners, 0.01, spacing, mask=allowed.astype(np.uint8))
        pixels = np.zeros((0, 2), np.float32) if found is None else found.reshape(-1, 2)
        z = depth_at(depth, pixels)
        pixels = pixels[z > 0]
        key_points = backproject_pixels(pixels, z[z > 0], intrinsics)
        key_pose, tracked, keyframes, key_count = pose, pixels.astype(np.float32), keyframes + 1, len(pixels)

    for image, depth, mask in zip(images, depths, moving):
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        if previous_gray is None:
            rotations.append(np.eye(3))
            translations.append(np.zeros(3))
            new_keyframe(gray, depth, mask, (np.eye(3), np.zeros(3)))
            previous_gray = gray
            continue
        pose = None
        if len(tracked) >= 3:
            moved, status, _ = cv2.calcOpticalFlowPyrLK(previous_gray, gray, tracked, None, **lk)
            back, status_back, _ = cv2.calcOpticalFlowPyrLK(gray, previous_gray, moved, None, **lk)
            ok = (status.ravel() == 1) & (status_back.ravel() == 1)
            ok &= np.linalg.norm(back.reshape(-1, 2) - tracked, axis=1) < params.track_px
            moved = moved.reshape(-1, 2)
            z = depth_at(depth, moved)
            ok &= z > 0
            if mask is not None:
                ok &= ~_mask_at(mask, moved)
            key_points, tracked = key_points[ok], moved[ok].astype(np.float32)
            points = backproject_pixels(tracked, z[ok], intrinsics)
            fit = rigid_ransac(points, key_points, params, rng)
            if fit is not None:
                r_key_cam, t_key_cam, inliers = fit
                pose = (key_pose[0] @ r_key_cam, key_pose[0] @ t_key_cam + key_pose[1])
                key_points, tracked = key_points[inliers], tracked[inliers]
                variance = key_variance + rotation_variance(points[inliers], key_points, r_key_cam, t_key_cam)
                worst = max(worst, variance)
        if pose is None:
            solved = False
            pose = (rotations[-1], translations[-1])
        rotations.append(pose[0])
        translations.append(pose[1])
        if len(tracked) < max(params.min_tracked, key_count // 2):
            new_keyframe(gray, depth, mask, pose)
            key_variance = variance
        previous_gray = gray
    sigma_deg = float(np.degrees(np.sqrt(worst)))
    solved &= sigma_deg <= params.max_sigma_deg
    return CameraMotion(np.array(rotations), np.array(translations), solved, keyframes, sigma_deg)


def depth_agreement(
    points: np.ndarray,
    rotation: np.ndarray,
    translation: np.ndarray,
    other_depth: np.ndarray,
    intrinsics: tuple[float, float, float, float],
    tolerance_m: float,
    colours: np.ndarray | None = None,
    other_colours: np.ndarray | None = None,
    colour_tolerance: float = 0.0,
) -> np.ndarray:
    """(N,) int8 for (N, 3) points of one frame's camera, seen from another frame's camera (``R p + t``) on that
    frame's depth: 1 where the depth there agrees (within ``tolerance_m`` plus 1 % of the depth: the point
    stayed put), -1 where it sees farther (the point was not there: it moved), 0 where it cannot tell (out
    of view, no depth, or something nearer in front). With the points' (N, C) ``colours`` and the other
    frame's (H, W, C) ``other_colours``, agreeing depth also needs a colour within ``colour_tolerance``
    (largest channel difference): a surface sliding along itself keeps its depth but not its texture."""
    moved = points @ rotation.T + translation
    height, width = other_depth.shape
    z = moved[:, 2]
    ahead = z > 1e-6
    pixels = np.round(project(moved[ahead], intrinsics)).astype(np.int64)
    u = np.full(len(z), -1, np.int64)
    v = np.full(len(z), -1, np.int64)
    u[ahead], v[ahead] = pixels[:, 0], pixels[:, 1]
    inside = ahead & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    seen = np.zeros(len(z))
    seen[inside] = other_depth[v[inside], u[inside]]
    gap = seen - z
    limit = tolerance_m + 0.01 * z
    verdict = np.zeros(len(z), np.int8)
    known = inside & (seen > 0)
    agrees = known & (np.abs(gap) <= limit)
    moved_away = known & (gap > limit)
    if colours is not None and other_colours is not None:
        candidates = np.flatnonzero(agrees)
        seen_colour = other_colours[v[candidates], u[candidates]].astype(np.int16)
        differs = candidates[np.abs(seen_colour - colours[candidates].astype(np.int16)).max(axis=1) > colour_tolerance]
        agrees[differs], moved_away[differs] = False, True
    verdict[agrees] = 1
    verdict[moved_away] = -1
    return verdict
