"""hands: per-frame 21 hand joints (MediaPipe / OpenPose order) in pixels and camera metres.

Output ``hands.parquet`` (``HANDS_SCHEMA``), one row per decoded frame: ``detected`` (False: no
hand found, joints are NaN, never invented), ``joints_px`` (decoded-frame pixels), ``joints_cam_m``
(OpenCV camera frame), ``handedness`` and ``score``. Backends: ``workers.backends.hands``.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from pydantic import Field, SerializeAsAny

from pipeline.artifact import Artifact
from pipeline.stage import Inputs, Resources, VideoContext
from stages.backend_stage import BackendStage, BackendStageParams
from stages.decode import FRAMES, VIDEO, read_frames
from workers.backends import BackendParams
from workers.backends.hands import HANDS_BACKENDS
from workers.formats import HANDS_SCHEMA, JOINTS_2D, JOINTS_3D, column_array, fixed_list
from workers.geometry.hand import NUM_JOINTS
from workers.tracks import HandTrack

HANDS = Artifact("hands", "hands.parquet", HANDS_SCHEMA)


class HandsParams(BackendStageParams):
    registry = HANDS_BACKENDS
    backend: SerializeAsAny[BackendParams] = Field(
        default_factory=HANDS_BACKENDS.default_params,
        description=f"which estimator (its name: {', '.join(HANDS_BACKENDS.names())}), and its settings",
    )


def hands_table(frame_index: np.ndarray, track: HandTrack) -> pa.Table:
    return pa.Table.from_arrays(
        [
            pa.array(np.asarray(frame_index, np.int32)),
            pa.array(np.asarray(track.detected, bool)),
            fixed_list(track.joints_px, JOINTS_2D),
            fixed_list(track.joints_cam, JOINTS_3D),
            pa.array(list(track.handedness), pa.string()),
            pa.array(np.asarray(track.score, np.float32)),
        ],
        schema=HANDS_SCHEMA,
    )


def read_hands(inputs: Inputs) -> HandTrack:
    table = inputs.read_table(HANDS)
    return HandTrack(
        detected=table.column("detected").to_numpy(zero_copy_only=False).astype(bool),
        joints_px=column_array(table, "joints_px", (NUM_JOINTS, 2)),
        joints_cam=column_array(table, "joints_cam_m", (NUM_JOINTS, 3)),
        handedness=[str(h) for h in table.column("handedness").to_pylist()],
        score=table.column("score").to_numpy().astype(np.float64),
    )


class Hands(BackendStage):
    name = "hands"
    version = "1"
    inputs = (FRAMES, VIDEO)
    outputs = (HANDS,)
    Params = HandsParams
    resources = Resources(num_cpus=1.0)
    registry = HANDS_BACKENDS
    params: HandsParams

    def process(self, ctx: VideoContext) -> None:
        frames = read_frames(ctx.inputs)
        track = self.backend.estimate(ctx.video, frames)
        ctx.output.write_table(HANDS, hands_table(frames.frame_index, track))
        ctx.frames = len(frames)
