"""The object rotation cue R_obj_ij: ICP between two frames' masked point clouds."""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline import progress
from workers.geometry.icp import ICPParams, icp_relative_rotation


class ObjectCueParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    max_points: int = Field(
        1500, ge=30, description="points per cloud given to ICP (seeded uniform subset); cost grows with it"
    )
    voxel_ratio: float = Field(0.05, ge=0, description="ICP voxel size as a fraction of the cloud's RMS radius")
    max_correspondence_ratio: float = Field(
        0.3, gt=0, description="ICP correspondence threshold as a fraction of the RMS radius"
    )
    max_iterations: int = Field(30, ge=1, description="ICP iterations per frame pair at most")
    min_points: int = Field(30, ge=3, description="fewer points in either cloud: no object cue for the pair")


def subsample(points: np.ndarray, count: int, frame: int) -> np.ndarray:
    if len(points) <= count:
        return points
    rng = np.random.default_rng([zlib.crc32(b"icp"), int(frame)])
    return points[np.sort(rng.choice(len(points), count, replace=False))]


@dataclass(frozen=True)
class ObjectCues:
    """The ICP cue of each frame pair, with how well ICP fitted (the object cue's own evidence)."""

    rotations: np.ndarray  # (P, 3, 3) mapping frame i's cloud onto frame j's; identity where missing
    ok: np.ndarray  # (P,) bool: both clouds had enough points
    fitness: np.ndarray  # (P,) share of source points with a correspondence within the threshold (0 where missing)
    rmse_ratio: np.ndarray  # (P,) inlier RMSE in units of the source cloud's RMS radius (1 where missing)


def object_rotations(
    points: list[np.ndarray], pairs: list[tuple[int, int]], params: ObjectCueParams, init: np.ndarray | None = None
) -> ObjectCues:
    """ICP rotations mapping frame i's cloud onto frame j's for every pair, with their fit.

    ``init`` (P, 3, 3), optional: per-pair starting rotations for ICP to refine.
    """
    icp = ICPParams(
        voxel_ratio=params.voxel_ratio,
        max_correspondence_ratio=params.max_correspondence_ratio,
        max_iterations=params.max_iterations,
        min_points=params.min_points,
    )
    clouds: dict[int, np.ndarray] = {}
    rotations = np.tile(np.eye(3), (len(pairs), 1, 1))
    ok = np.zeros(len(pairs), bool)
    fitness = np.zeros(len(pairs))
    rmse = np.ones(len(pairs))
    for k, (i, j) in enumerate(progress.track(pairs, unit="pairs")):
        for f in (i, j):
            if f not in clouds:
                clouds[f] = subsample(points[f], params.max_points, f)
        result = icp_relative_rotation(clouds[i], clouds[j], icp, None if init is None else init[k])
        if result.rotation is not None:
            rotations[k], ok[k] = result.rotation, True
            fitness[k], rmse[k] = result.fitness, result.inlier_rmse / max(result.source_radius, 1e-12)
    return ObjectCues(rotations, ok, fitness, rmse)
