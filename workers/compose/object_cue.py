"""The object rotation cue R_obj_ij: from the frames' optical flow lifted by the point map (``flow``), or
ICP between the two frames' masked point clouds (``icp``, and where flow finds too few correspondences).

Why flow by default (``workers.geometry.flow_rotation``): over the 32 selection clips ICP's consecutive-pair
error has a median of 2.69 degrees and it under-turns; flow's is 1.53 (docs/method.md, "The flow cue").
"""

from __future__ import annotations

import zlib
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline import progress
from workers.geometry.camera import Intrinsics
from workers.geometry.flow_rotation import FlowRotationParams, flow_relative_rotation
from workers.geometry.icp import ICPParams, icp_relative_rotation


class ObjectCueParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["flow", "icp"] = Field(
        "flow",
        description="flow: the frames' optical flow lifted by the point map, ICP where it finds too few "
        "correspondences; icp: ICP only (the paper's cue)",
    )
    flow_consistency_px: float = Field(
        0.5, gt=0, description="largest forward-backward flow error (pixels) of a flow correspondence"
    )
    flow_match_px: float = Field(
        1.5, gt=0, description="largest distance (pixels) from a flowed point to the other frame's nearest point"
    )
    min_correspondences: int = Field(
        50, ge=3, description="fewer consistent flow correspondences: the pair's cue is ICP's"
    )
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


class GreyFrames:
    """A video's frames in grey for the flow cue, decoded when first asked for; the last ``keep`` are kept (pairs
    span up to 7 frames in training)."""

    def __init__(self, image: Callable[[int], np.ndarray], intrinsics: Intrinsics, keep: int = 8):
        self._image, self.intrinsics, self._keep = image, intrinsics, keep
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()

    def __call__(self, k: int) -> np.ndarray:
        import cv2

        if k in self._cache:
            self._cache.move_to_end(k)
        else:
            self._cache[k] = cv2.cvtColor(self._image(k), cv2.COLOR_RGB2GRAY)
            while len(self._cache) > self._keep:
                self._cache.popitem(last=False)
        return self._cache[k]

    def clear(self) -> None:
        """Drop the kept frames (a training video holds its inputs for every epoch; the cue needs them once)."""
        self._cache.clear()


@dataclass(frozen=True)
class ObjectCues:
    """The object cue of each frame pair, with how well it fitted (the object cue's own evidence)."""

    rotations: np.ndarray  # (P, 3, 3) mapping frame i's cloud onto frame j's; identity where missing
    ok: np.ndarray  # (P,) bool: both clouds had enough points
    fitness: np.ndarray  # (P,) share of source points with a correspondence (0 where missing)
    rmse_ratio: np.ndarray  # (P,) residual in units of the cloud's RMS radius (1 where missing)
    from_flow: np.ndarray  # (P,) bool: the flow cue (else ICP's)


def object_rotations(
    points: list[np.ndarray],
    pairs: list[tuple[int, int]],
    params: ObjectCueParams,
    init: np.ndarray | None = None,
    grey: GreyFrames | None = None,
) -> ObjectCues:
    """Rotations mapping frame i's cloud onto frame j's for every pair, with their fit.

    ``init`` (P, 3, 3), optional: per-pair starting rotations for ICP to refine. ``grey``: the video's frames,
    needed by the ``flow`` method.
    """
    if params.method == "flow" and grey is None:
        raise ValueError("the flow object cue needs the video's frames (grey=GreyFrames(...))")
    flow = FlowRotationParams(
        consistency_px=params.flow_consistency_px,
        match_px=params.flow_match_px,
        min_correspondences=params.min_correspondences,
    )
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
    from_flow = np.zeros(len(pairs), bool)
    for k, (i, j) in enumerate(progress.track(pairs, unit="pairs")):
        for f in (i, j):
            if f not in clouds:
                clouds[f] = subsample(points[f], params.max_points, f)
        if grey is not None and params.method == "flow" and min(len(clouds[i]), len(clouds[j])) >= params.min_points:
            by_flow = flow_relative_rotation(grey(i), grey(j), points[i], points[j], grey.intrinsics, flow)
            if by_flow.rotation is not None:
                rotations[k], ok[k], from_flow[k] = by_flow.rotation, True, True
                fitness[k], rmse[k] = by_flow.fitness, by_flow.residual_ratio
                continue
        result = icp_relative_rotation(clouds[i], clouds[j], icp, None if init is None else init[k])
        if result.rotation is not None:
            rotations[k], ok[k] = result.rotation, True
            fitness[k], rmse[k] = result.fitness, result.inlier_rmse / max(result.source_radius, 1e-12)
    return ObjectCues(rotations, ok, fitness, rmse, from_flow)
