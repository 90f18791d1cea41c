"""Relative object rotation from dense optical flow lifted by the point map: the object cue where the
object shows texture or shading.

ICP matches each point to its nearest neighbour in the other cloud. Under mask-boundary errors and depth
noise those matches pull towards no motion, so ICP under-turns (about half the true turn on the synthetic
selection clips, docs/method.md), and it cannot see a sphere or a can spin at all. Optical flow follows
what the pixels show instead: each point of frame i's cloud is projected into the image, carried to frame
j by DIS optical flow (kept only where the backward flow returns it to within ``consistency_px``: occluded,
textureless and boundary pixels fail), lifted again with the depth of frame j's nearest cloud point, and
the rotation is the robust (iteratively reweighted, Cauchy) Kabsch fit of the centred correspondences.
The flow is computed in a box around the two clouds only.
Background leaking into the mask does not move with the object; the reweighting leaves it out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workers.geometry.alignment import umeyama
from workers.geometry.camera import Intrinsics, backproject_pixels, project

REWEIGHTING_STEPS = 8


@dataclass(frozen=True)
class FlowRotationParams:
    consistency_px: float = 0.5
    """Largest forward-backward flow error (pixels) of a kept correspondence."""
    match_px: float = 1.5
    """Largest distance (pixels) from a flowed point to frame j's nearest cloud point, whose depth it takes."""
    min_correspondences: int = 50
    """Fewer kept correspondences: no flow rotation for the pair (the caller falls back to ICP)."""
    kernel: float = 1.0
    """Cauchy kernel width in robust standard deviations of the residuals (1.4826 x their median)."""
    window_margin: float = 0.5
    """Flow is computed in the box around both clouds grown by this share of its size on each side."""


@dataclass(frozen=True)
class FlowRotation:
    rotation: np.ndarray | None
    """(3, 3) mapping frame i's centred correspondences onto frame j's, or None (too few of them)."""
    correspondences: int
    fitness: float
    """Share of frame i's cloud points with a kept correspondence."""
    residual_ratio: float
    """Median correspondence residual after the fit, in units of the correspondences' RMS radius (1 if none)."""


def dense_flow(grey_i: np.ndarray, grey_j: np.ndarray) -> np.ndarray:
    """(H, W, 2) DIS optical flow (OpenCV's medium preset) from frame i to frame j, in pixels."""
    import cv2

    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)  # type: ignore[attr-defined]
    return np.asarray(dis.calc(np.ascontiguousarray(grey_i), np.ascontiguousarray(grey_j), None))


def flow_window(pixels: np.ndarray, shape: tuple[int, ...], margin: float) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): the box around both clouds' pixels, grown by ``margin`` of its size on each side (and at
    least 16 pixels), within the frame: flow is computed there only (its cost grows with the pixels)."""
    height, width = shape[:2]
    low, high = np.nanmin(pixels, axis=0), np.nanmax(pixels, axis=0)
    grow = np.maximum(margin * (high - low), 16.0)
    x0, y0 = np.maximum(np.floor(low - grow), 0).astype(int)
    x1, y1 = np.minimum(np.ceil(high + grow) + 1, [width, height]).astype(int)
    return int(x0), int(y0), int(x1), int(y1)


def robust_kabsch(source: np.ndarray, target: np.ndarray, kernel: float) -> tuple[np.ndarray, np.ndarray]:
    """(rotation, residuals): the rotation mapping (N, 3) ``source`` onto ``target``, both centred on their
    weighted means, reweighted by a Cauchy kernel on the residuals ``REWEIGHTING_STEPS`` times."""
    weights = np.ones(len(source))
    rotation = np.eye(3)
    residuals = np.zeros(len(source))
    for _ in range(REWEIGHTING_STEPS):
        _, rotation, translation = umeyama(source, target, with_scale=False, weights=weights)
        residuals = np.linalg.norm(source @ rotation.T + translation - target, axis=1)
        scale = 1.4826 * float(np.median(residuals)) + 1e-12
        weights = 1.0 / (1.0 + (residuals / (kernel * scale)) ** 2)
    return rotation, residuals


def flow_relative_rotation(
    grey_i: np.ndarray,
    grey_j: np.ndarray,
    cloud_i: np.ndarray,
    cloud_j: np.ndarray,
    intrinsics: Intrinsics,
    params: FlowRotationParams = FlowRotationParams(),
) -> FlowRotation:
    """The rotation taking the object from frame i to frame j, from the (H, W) uint8 grey frames and the
    two (N, 3) camera-frame clouds (the point map's points under the mask)."""
    from scipy.spatial import cKDTree

    cloud_i = np.asarray(cloud_i, np.float64).reshape(-1, 3)
    cloud_j = np.asarray(cloud_j, np.float64).reshape(-1, 3)
    cloud_i = cloud_i[np.isfinite(cloud_i).all(axis=1) & (cloud_i[:, 2] > 0)]
    cloud_j = cloud_j[np.isfinite(cloud_j).all(axis=1) & (cloud_j[:, 2] > 0)]
    none = FlowRotation(None, 0, 0.0, 1.0)
    if min(len(cloud_i), len(cloud_j)) < params.min_correspondences:
        return none
    start, pixels_j = project(cloud_i, intrinsics), project(cloud_j, intrinsics)
    x0, y0, x1, y1 = flow_window(np.concatenate([start, pixels_j]), grey_i.shape, params.window_margin)
    origin = np.array([x0, y0])
    limit = np.array([x1 - x0 - 1, y1 - y0 - 1])
    forward = dense_flow(grey_i[y0:y1, x0:x1], grey_j[y0:y1, x0:x1])
    backward = dense_flow(grey_j[y0:y1, x0:x1], grey_i[y0:y1, x0:x1])
    at = np.clip(np.rint(start).astype(int) - origin, 0, limit)
    end = start + forward[at[:, 1], at[:, 0]]
    back = np.clip(np.rint(end).astype(int) - origin, 0, limit)
    kept = np.linalg.norm(end + backward[back[:, 1], back[:, 0]] - start, axis=1) < params.consistency_px
    distance, nearest = cKDTree(pixels_j).query(end)
    kept &= distance < params.match_px
    count = int(kept.sum())
    if count < params.min_correspondences:
        return FlowRotation(None, count, count / len(cloud_i), 1.0)
    source = cloud_i[kept]
    target = backproject_pixels(end[kept], cloud_j[nearest[kept], 2], intrinsics)
    rotation, residuals = robust_kabsch(source, target, params.kernel)
    radius = float(np.sqrt(((source - source.mean(axis=0)) ** 2).sum(axis=1).mean()))
    return FlowRotation(rotation, count, count / len(cloud_i), float(np.median(residuals)) / max(radius, 1e-12))
