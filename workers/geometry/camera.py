"""The pinhole camera (OpenCV axes: x right, y down, z forward): projection and back-projection."""

from __future__ import annotations

import numpy as np

Intrinsics = tuple[float, float, float, float]
"""(fx, fy, cx, cy) in pixels."""


def project(points_cam: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Pinhole projection of (..., 3) camera-frame points to (..., 2) pixels (NaN at zero depth)."""
    fx, fy, cx, cy = intrinsics
    z = np.where(np.abs(points_cam[..., 2]) < 1e-9, np.nan, points_cam[..., 2])
    return np.stack([fx * points_cam[..., 0] / z + cx, fy * points_cam[..., 1] / z + cy], axis=-1)


def backproject(depth: np.ndarray, mask: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(N, 3) camera-frame points of the pixels where ``mask`` is set and depth is positive."""
    fx, fy, cx, cy = intrinsics
    ys, xs = np.nonzero(mask & (depth > 0))
    z = depth[ys, xs].astype(np.float64)
    return np.stack([(xs - cx) * z / fx, (ys - cy) * z / fy, z], axis=1)


def backproject_pixels(pixels: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(N, 3) camera-frame points of (N, 2) sub-pixel positions with their (N,) depths."""
    fx, fy, cx, cy = intrinsics
    z = np.asarray(depth, dtype=np.float64)
    return np.stack([(pixels[:, 0] - cx) * z / fx, (pixels[:, 1] - cy) * z / fy, z], axis=1)
