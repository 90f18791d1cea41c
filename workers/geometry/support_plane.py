"""The support plane (the table) in a frame's depth: RANSAC over point triples, refit on its inliers.

Used by the ``rgbd`` mask (what lies on the plane is not the object) and by the point maps, which record
each frame's plane so that compose can tell an object that rolls on it (``workers.geometry.rolling``).
One plane per frame, so a moving camera needs nothing else.
"""

from __future__ import annotations

import numpy as np

RANSAC_TRIES = 60
"""Plane hypotheses (point triples) tried per frame."""
TOLERANCE_M = 0.006
"""Points this close to the plane (plus 1 % of their depth, the depth error growing with distance) are on it."""
MIN_SHARE = 0.2
"""A plane holding less than this share of the frame's sampled points is not the support plane."""
NO_PLANE = np.full(4, np.nan)


def points_of(depth: np.ndarray, intrinsics: tuple[float, float, float, float]) -> np.ndarray:
    """(3, H, W) camera-frame points of every pixel (depth 0 gives the origin), as x, y and z planes: the
    whole-frame tests read one coordinate at a time."""
    fx, fy, cx, cy = intrinsics
    height, width = depth.shape
    xs = (np.arange(width, dtype=np.float32) - np.float32(cx)) / np.float32(fx)
    ys = (np.arange(height, dtype=np.float32) - np.float32(cy)) / np.float32(fy)
    return np.stack([xs[None, :] * depth, ys[:, None] * depth, depth])


def fit_plane(
    points: np.ndarray, valid: np.ndarray, rng: np.random.Generator, tolerance: float, min_share: float
) -> tuple[np.ndarray, np.float32] | None:
    """(unit normal (float32), offset) of the frame's dominant plane, ``normal . x = offset``, from a random
    sample of up to 3000 of the ``valid`` pixels of ``points`` (3, H, W); None when no plane holds
    ``min_share`` of the sample."""
    flat = rng.integers(0, valid.size, size=6000)
    flat = flat[valid.ravel()[flat]][:3000]
    if len(flat) < 50:
        return None
    sample = np.ascontiguousarray(points.reshape(3, -1)[:, flat].T)
    a, b, c = sample[rng.integers(0, len(sample), size=(RANSAC_TRIES, 3))].transpose(1, 0, 2)
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    usable = norms >= 1e-9
    normals[usable] /= norms[usable, None]
    distances = np.abs(((sample[None] - a[:, None]) @ normals[:, :, None])[..., 0]).T  # (sample, hypothesis)
    counts = np.where(usable, (distances < (tolerance + 0.01 * sample[:, 2])[:, None]).sum(axis=0), 0)
    best = int(np.argmax(counts))  # the first of the largest counts, as a loop keeping strict improvements
    if counts[best] == 0 or counts[best] < min_share * len(sample):
        return None
    normal, origin = normals[best], a[best]
    inliers = sample[np.abs((sample - origin) @ normal) < tolerance + 0.01 * sample[:, 2]]
    centre = inliers.mean(axis=0)
    normal = np.linalg.svd(inliers - centre, full_matrices=False)[2][-1].astype(np.float32)
    return normal, np.float32(normal @ centre)


def plane_pixels(
    points: np.ndarray, valid: np.ndarray, rng: np.random.Generator, tolerance: float, min_share: float
) -> np.ndarray:
    """(H, W) bool: the ``valid`` pixels on the frame's dominant plane (none when there is no plane)."""
    plane = fit_plane(points, valid, rng, tolerance, min_share)
    if plane is None:
        return np.zeros(valid.shape, bool)
    normal, offset = plane
    distance = np.abs(points[0] * normal[0] + points[1] * normal[1] + points[2] * normal[2] - offset)
    return valid & (distance < tolerance + 0.01 * points[2])


def support_plane(
    depth: np.ndarray,
    intrinsics: tuple[float, float, float, float],
    exclude: np.ndarray | None,
    rng: np.random.Generator,
    tolerance: float = TOLERANCE_M,
    min_share: float = MIN_SHARE,
) -> np.ndarray:
    """(4,) the frame's support plane ``(n_x, n_y, n_z, d)`` with ``n . x = d`` in the camera frame and the
    normal facing the camera (so a point's height above the plane is ``n . x - d``), from ``depth`` (H, W;
    0 or non-finite where none) away from the ``exclude`` pixels (the object); NaN when there is none."""
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    valid = depth > 0
    if exclude is not None:
        valid &= ~exclude
    plane = fit_plane(points_of(depth, intrinsics), valid, rng, tolerance, min_share)
    if plane is None:
        return NO_PLANE.copy()
    normal, offset = np.asarray(plane[0], np.float64), float(plane[1])
    if offset > 0:  # the camera (the origin) lies on the side the normal points to
        normal, offset = -normal, -offset
    return np.array([*normal, offset])
