"""pointmap: per-frame 3D points of the object in the camera frame (the paper's P'_i).

Reads the decoded frames, the object masks and the hand (what moves besides the camera); a backend
(``workers.backends.pointmap``) gives the points under the mask, of which at most ``max_points`` are kept
(a seeded uniform subset). Output
``points.parquet`` (``POINTS_SCHEMA``), one row per decoded frame: ``points_xyz_m`` (flattened
(N, 3) float32, camera frame, metres up to the backend's scale), ``num_points``, ``centroid_xyz_m``,
``spread_m`` (RMS distance to the centroid: the paper's scale proxy sigma_i), ``confidence``, and the
camera pose ``T_cam0_cam`` (``cam_quat_xyzw``, ``cam_t_xyz_m``, relative to the first frame's camera)
with ``cam_pose_valid`` when the backend estimates camera motion, and the support plane (the table:
``support_plane``, NaN where the backend did not see one; compose tells a rolling object by it). The
run's summary says per video whether the camera was tracked or taken as still (a backend without camera
motion, or a clip whose motion it could not solve), so a fallback to a still camera is not silent.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from pydantic import Field, SerializeAsAny

from pipeline.artifact import Artifact
from pipeline.stage import Inputs, Resources, VideoContext
from stages.backend_stage import BackendStage, BackendStageParams
from stages.decode import FRAMES, VIDEO, read_frames
from stages.hands import HANDS, read_hands
from stages.mask import MASKS, read_masks
from workers.backends import BackendParams
from workers.backends.pointmap import POINTMAP_BACKENDS
from workers.formats import PLANE, POINTS_SCHEMA, QUAT, VEC3, column_array, fixed_list
from workers.seeding import video_rng
from workers.tracks import PointTrack

POINTS = Artifact("pointmap", "points.parquet", POINTS_SCHEMA)


class PointmapParams(BackendStageParams):
    registry = POINTMAP_BACKENDS
    backend: SerializeAsAny[BackendParams] = Field(
        default_factory=POINTMAP_BACKENDS.default_params,
        description=f"which estimator (its name: {', '.join(POINTMAP_BACKENDS.names())}), and its settings",
    )
    max_points: int = Field(5000, ge=1, description="masked points kept per frame (uniform random subset, seeded)")
    seed: int = Field(0, description="seed of the point subsampling")


def subsampled(track: PointTrack, max_points: int, rng: np.random.Generator) -> PointTrack:
    """At most ``max_points`` points per frame (a uniform subset in the original order), statistics recomputed."""
    clouds = [
        cloud[np.sort(rng.choice(len(cloud), max_points, replace=False))] if len(cloud) > max_points else cloud
        for cloud in track.points
    ]
    return PointTrack.from_clouds(
        clouds, track.confidence, track.cam_quat_xyzw, track.cam_t_xyz_m, track.cam_pose_valid, track.support_plane
    )


def points_table(frame_index: np.ndarray, track: PointTrack) -> pa.Table:
    return pa.Table.from_arrays(
        [
            pa.array(np.asarray(frame_index, np.int32)),
            pa.array([np.asarray(c, np.float32).reshape(-1) for c in track.points], pa.list_(pa.float32())),
            pa.array([len(c) for c in track.points], pa.int32()),
            fixed_list(track.centroid.reshape(-1, 3), VEC3),
            pa.array(track.spread, pa.float64()),
            pa.array(np.asarray(track.confidence, np.float32)),
            fixed_list(track.cam_quat_xyzw, QUAT),
            fixed_list(track.cam_t_xyz_m, VEC3),
            pa.array(np.asarray(track.cam_pose_valid, bool)),
            fixed_list(track.support_plane, PLANE),
        ],
        schema=POINTS_SCHEMA,
    )


def read_points(inputs: Inputs) -> PointTrack:
    table = inputs.read_table(POINTS)
    return PointTrack(
        points=[np.asarray(c, np.float32).reshape(-1, 3) for c in table.column("points_xyz_m").to_pylist()],
        centroid=column_array(table, "centroid_xyz_m", (3,)),
        spread=table.column("spread_m").to_numpy(zero_copy_only=False).astype(np.float64),
        confidence=table.column("confidence").to_numpy().astype(np.float64),
        cam_quat_xyzw=column_array(table, "cam_quat_xyzw", (4,)),
        cam_t_xyz_m=column_array(table, "cam_t_xyz_m", (3,)),
        cam_pose_valid=table.column("cam_pose_valid").to_numpy(zero_copy_only=False).astype(bool),
        support_plane=column_array(table, "support_plane", (4,)),
    )


def read_camera_motion(inputs: Inputs) -> tuple[np.ndarray, np.ndarray] | None:
    """The camera's motion ``T_cam0_cam`` per frame ((T, 4) xyzw quaternions, (T, 3) translations) when the
    point map knows it for every frame; None: the camera is taken as still."""
    table = inputs.read_table(POINTS, columns=["cam_quat_xyzw", "cam_t_xyz_m", "cam_pose_valid"])
    if not table.column("cam_pose_valid").to_numpy(zero_copy_only=False).all():
        return None
    return column_array(table, "cam_quat_xyzw", (4,)), column_array(table, "cam_t_xyz_m", (3,))


class Pointmap(BackendStage):
    name = "pointmap"
    version = "2"
    inputs = (FRAMES, VIDEO, MASKS, HANDS)
    outputs = (POINTS,)
    Params = PointmapParams
    resources = Resources(num_cpus=1.0)
    registry = POINTMAP_BACKENDS
    params: PointmapParams

    def process(self, ctx: VideoContext) -> None:
        frames = read_frames(ctx.inputs)
        track = self.backend.reconstruct(ctx.video, frames, read_masks(ctx.inputs), read_hands(ctx.inputs))
        rng = video_rng(self.params.seed, ctx.video.video_id, "pointmap-subsample")
        ctx.output.write_table(POINTS, points_table(frames.frame_index, subsampled(track, self.params.max_points, rng)))
        ctx.frames = len(frames)
        ctx.verdict = "camera tracked" if track.cam_pose_valid.all() else "camera taken as still"
