"""hands: per-frame 21 hand joints (MediaPipe / OpenPose order) in pixels and camera metres.

Output ``hands.parquet``, one row per decoded frame: ``detected`` (False: no hand found, joints
are NaN, never invented), ``joints_px`` (decoded-frame pixels), ``joints_cam_m`` (OpenCV camera
frame), ``handedness`` and ``score``.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.stage import Resources, StageParams, VideoContext
from stages.backend_stage import BackendStage
from workers.mediapipe_hands import MediaPipeHandsParams
from workers.provided import ProvidedHandsParams
from workers.synthetic.hands import SyntheticHandsParams
from workers.wilor_hands import WiLoRHandsParams
from workers.tables import JOINTS_2D, JOINTS_3D, fixed_list

HANDS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("detected", pa.bool_()),
        ("joints_px", JOINTS_2D),
        ("joints_cam_m", JOINTS_3D),
        ("handedness", pa.string()),
        ("score", pa.float32()),
    ]
)


class HandsParams(StageParams):
    backend: Annotated[SyntheticHandsParams | ProvidedHandsParams | MediaPipeHandsParams | WiLoRHandsParams,
                       Field(discriminator="name")] = Field(
        default_factory=MediaPipeHandsParams, description="which estimator (its ``name``), and its settings")


def hands_table(frame_index, detected, joints_px, joints_cam, handedness, score) -> pa.Table:
    return pa.Table.from_arrays(
        [pa.array(np.asarray(frame_index, np.int32)), pa.array(np.asarray(detected, bool)), fixed_list(joints_px, JOINTS_2D),
         fixed_list(joints_cam, JOINTS_3D), pa.array(list(handedness), pa.string()), pa.array(np.asarray(score, np.float32))],
        schema=HANDS_SCHEMA,
    )


class Hands(BackendStage):
    name = "hands"
    version = "1"
    inputs = ("decode",)
    outputs = {"hands.parquet": HANDS_SCHEMA}
    Params = HandsParams
    resources = Resources(num_cpus=1.0)
    backends = {"synthetic": "workers.synthetic.hands:SyntheticHands", "provided": "workers.provided:ProvidedHands",
                "mediapipe": "workers.mediapipe_hands:MediaPipeHands", "wilor": "workers.wilor_hands:WiLoRHands"}
    params: HandsParams

    def process(self, ctx: VideoContext) -> None:
        result = self.backend.run(ctx.video, ctx.inputs["decode"])
        ctx.output.write_table("hands.parquet", hands_table(*result))
        ctx.frames = len(result[0])
