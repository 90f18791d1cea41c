"""pointmap: per-frame 3D points of the object in the camera frame (the paper's P'_i).

Reads the decoded frames and the object masks; a backend gives dense geometry, and the points
under the mask are kept. Output ``points.parquet``, one row per decoded frame:
``points_xyz_m`` (flattened (N, 3) float32, camera frame, metres up to the backend's scale,
at most ``max_points``), ``num_points``, ``centroid_xyz_m``, ``spread_m`` (RMS distance to the
centroid: the paper's scale proxy sigma_i), ``confidence``, and the camera pose ``T_cam0_cam``
(``cam_quat_xyzw``, ``cam_t_xyz_m``, relative to the first frame's camera) with
``cam_pose_valid`` when the backend estimates camera motion.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.stage import Resources, StageParams, VideoContext
from stages.backend_stage import BackendStage
from workers.monocular_depth import MonocularDepthParams
from workers.multiview import MultiViewParams
from workers.provided import RGBDPointmapParams
from workers.synthetic.pointmap import SyntheticPointmapParams
from workers.tables import QUAT, VEC3, fixed_list

POINTS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("points_xyz_m", pa.list_(pa.float32())),
        ("num_points", pa.int32()),
        ("centroid_xyz_m", VEC3),
        ("spread_m", pa.float64()),
        ("confidence", pa.float32()),
        ("cam_quat_xyzw", QUAT),
        ("cam_t_xyz_m", VEC3),
        ("cam_pose_valid", pa.bool_()),
    ]
)


class PointmapParams(StageParams):
    backend: Annotated[SyntheticPointmapParams | RGBDPointmapParams | MonocularDepthParams | MultiViewParams, Field(discriminator="name")] = Field(
        default_factory=MonocularDepthParams, description="which estimator (its ``name``), and its settings")
    max_points: int = Field(5000, ge=1, description="masked points kept per frame (uniform random subset, seeded)")
    seed: int = Field(0, description="seed of the point subsampling")


def points_table(frame_index, points: list[np.ndarray], confidence, cam_quat, cam_t, cam_valid, max_points: int, rng) -> pa.Table:
    flat, counts, centroids, spreads = [], [], [], []
    for cloud in points:
        if len(cloud) > max_points:
            cloud = cloud[np.sort(rng.choice(len(cloud), max_points, replace=False))]
        counts.append(len(cloud))
        flat.append(cloud.astype(np.float32).reshape(-1))
        centroid = cloud.mean(axis=0) if len(cloud) else np.full(3, np.nan)
        centroids.append(centroid)
        spreads.append(float(np.sqrt(((cloud - centroid) ** 2).sum(axis=1).mean())) if len(cloud) else float("nan"))
    return pa.Table.from_arrays(
        [pa.array(np.asarray(frame_index, np.int32)), pa.array(flat, pa.list_(pa.float32())), pa.array(counts, pa.int32()),
         fixed_list(np.array(centroids).reshape(-1, 3), VEC3), pa.array(spreads, pa.float64()),
         pa.array(np.asarray(confidence, np.float32)), fixed_list(cam_quat, QUAT), fixed_list(cam_t, VEC3),
         pa.array(np.asarray(cam_valid, bool))],
        schema=POINTS_SCHEMA,
    )


class Pointmap(BackendStage):
    name = "pointmap"
    version = "1"
    inputs = ("decode", "mask")
    outputs = {"points.parquet": POINTS_SCHEMA}
    Params = PointmapParams
    resources = Resources(num_cpus=1.0)
    backends = {"synthetic": "workers.synthetic.pointmap:SyntheticPointmap", "rgbd": "workers.provided:RGBDPointmap",
                "depth": "workers.monocular_depth:MonocularDepth", "vggt": "workers.multiview:MultiView",
                "pi3": "workers.multiview:MultiView", "flow3r": "workers.multiview:MultiView"}
    params: PointmapParams

    def process(self, ctx: VideoContext) -> None:
        from workers.synthetic.ground_truth import video_rng

        result = self.backend.run(ctx.video, ctx.inputs["decode"], ctx.inputs["mask"])
        rng = video_rng(self.params.seed, ctx.video.video_id, "pointmap-subsample")
        ctx.output.write_table("points.parquet", points_table(*result, max_points=self.params.max_points, rng=rng))
        ctx.frames = len(result[0])
