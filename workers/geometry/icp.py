"""Relative object rotation by ICP on two masked point clouds (the paper's R_obj).

Both clouds are centred on their centroids, as in the paper's objective
``argmin_R sum_k || R (p_k - p_bar) - (q_pi(k) - q_bar) ||^2``, then voxel-downsampled and
registered with open3d starting from the identity. Sizes are relative to the source cloud's RMS
radius, so the same parameters work for metric point maps and for point maps of unknown scale.
Too few points give a ``too_few_points`` result rather than a garbage rotation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Status = Literal["ok", "too_few_points"]


@dataclass(frozen=True)
class ICPResult:
    rotation: np.ndarray | None
    """(3, 3) rotation mapping the centred source cloud onto the centred target, or None."""
    status: Status
    fitness: float
    """Fraction of source points with a correspondence within the threshold."""
    inlier_rmse: float
    source_points: int
    target_points: int
    source_radius: float = float("nan")
    """RMS radius of the centred source cloud, the unit the thresholds are relative to."""


@dataclass(frozen=True)
class ICPParams:
    voxel_ratio: float = 0.05
    """Voxel size as a fraction of the source cloud's RMS radius (0: no downsampling)."""
    max_correspondence_ratio: float = 0.3
    """Correspondence distance threshold as a fraction of the RMS radius."""
    max_iterations: int = 30
    min_points: int = 30
    """Fewer points than this in either downsampled cloud: ``too_few_points``."""
    method: Literal["point_to_point", "point_to_plane"] = "point_to_point"


def _to_cloud(points: np.ndarray):
    import open3d as o3d

    cloud = o3d.geometry.PointCloud()
    cloud.points = o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64))
    return cloud


def icp_relative_rotation(
    source: np.ndarray, target: np.ndarray, params: ICPParams = ICPParams(), init: np.ndarray | None = None
) -> ICPResult:
    """Rotation taking the (N, 3) ``source`` cloud (frame i) onto the (M, 3) ``target`` cloud (frame j).

    ``init`` (3, 3) is the starting rotation (default identity): a prior estimate to refine.
    """
    import open3d as o3d

    source = np.asarray(source, dtype=np.float64).reshape(-1, 3)
    target = np.asarray(target, dtype=np.float64).reshape(-1, 3)
    source = source[np.isfinite(source).all(axis=1)]
    target = target[np.isfinite(target).all(axis=1)]
    if len(source) < params.min_points or len(target) < params.min_points:
        return ICPResult(None, "too_few_points", 0.0, float("nan"), len(source), len(target))
    source = source - source.mean(axis=0)
    target = target - target.mean(axis=0)
    radius = float(np.sqrt((source**2).sum(axis=1).mean()))
    if radius <= 0:
        return ICPResult(None, "too_few_points", 0.0, float("nan"), len(source), len(target))
    src, tgt = _to_cloud(source), _to_cloud(target)
    if params.voxel_ratio > 0:
        voxel = params.voxel_ratio * radius
        src, tgt = src.voxel_down_sample(voxel), tgt.voxel_down_sample(voxel)
    n_src, n_tgt = len(src.points), len(tgt.points)
    if n_src < params.min_points or n_tgt < params.min_points:
        return ICPResult(None, "too_few_points", 0.0, float("nan"), n_src, n_tgt)
    registration = o3d.pipelines.registration
    if params.method == "point_to_plane":
        search = o3d.geometry.KDTreeSearchParamHybrid(radius=0.5 * radius, max_nn=30)
        tgt.estimate_normals(search)
        estimator = registration.TransformationEstimationPointToPlane()
    else:
        estimator = registration.TransformationEstimationPointToPoint()
    start = np.eye(4)
    if init is not None:
        start[:3, :3] = init
    result = registration.registration_icp(
        src,
        tgt,
        params.max_correspondence_ratio * radius,
        start,
        estimator,
        registration.ICPConvergenceCriteria(max_iteration=params.max_iterations),
    )
    rotation = np.asarray(result.transformation)[:3, :3].copy()
    u, _, vt = np.linalg.svd(rotation)
    rotation = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return ICPResult(rotation, "ok", float(result.fitness), float(result.inlier_rmse), n_src, n_tgt, radius)
