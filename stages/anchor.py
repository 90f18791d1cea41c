"""anchor: the final object trajectory T_cam_obj(t): evidence-gated re-anchoring, a per-frame confidence, smoothing.

Every ``every`` frames (K; 0 turns it off, the paper's "w/o anchor") the rotation from the segment's first
frame s to its last frame e is estimated directly: ICP between the two frames' clouds started from the
chained estimate, weighted Procrustes between their joints, fused by the ComPose network on the window
(s, (s + e) / 2, e), whose gaps (K / 2) stay within the trained ``max_gap`` for K <= 6. The network is
compose's own checkpoint (from its ``compose.json``). The gate (``workers.geometry.anchoring.gate``)
applies each correction only as far as its evidence supports it, weighing the direct estimate's error
(ICP fitness, the hand's share) against the chained one's (its pairs' evidence,
``workers.compose.confidence``); it drops the turn ICP cannot see (a symmetric object's spin) and rejects
a correction its evidence cannot explain. What was kept is spread over the segment by SLERP.

The per-frame confidence accumulates each pair's error variance from its evidence (mask lost, hand absent,
ICP blind about an axis, cues disagreeing) and what each anchor removed (``workers.compose.confidence``).

Then centred sliding windows without phase lag: quaternion averaging for rotation, moving average
for translation (``rotation_window`` / ``translation_window`` frames; 1 turns each off).

Outputs: ``trajectory.parquet`` (final; ``ANCHOR_TRAJECTORY_SCHEMA``: with ``rotation_sigma_deg``,
``confidence`` and ``confidence_cue``), ``anchored.parquet`` (re-anchored, not smoothed; compose's own
output is the un-anchored one), ``world_trajectory.parquet``: ``T_world_obj = T_world_cam T_cam_obj``
with the world the first frame's camera, from the pointmap's camera poses when it gives them (a camera
without poses is taken as static, so this equals the camera-frame trajectory); and ``anchor.json``: each
anchor's proposed and applied correction, weight and reason, whether camera poses were used, and the
confidence summarised.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.artifact import Artifact
from pipeline.stage import Resources, Stage, StageParams, VideoContext
from stages.compose import CHECKPOINT_KEY, INFO, NETWORK_INPUTS, PAIRS, TRAJECTORY, read_video_inputs
from stages.pointmap import read_camera_motion
from workers.compose.confidence import ConfidenceParams
from workers.compose.object_cue import ObjectCueParams
from workers.devices import Device
from workers.formats import (
    ANCHOR_TRAJECTORY_SCHEMA,
    TRAJECTORY_SCHEMA,
    AnchorInfo,
    AnchorSegment,
    ComposeInfo,
    column_array,
    trajectory_table,
    with_confidence,
)
from workers.geometry.anchoring import GateParams

FINAL = Artifact("anchor", "trajectory.parquet", ANCHOR_TRAJECTORY_SCHEMA)
ANCHORED = Artifact("anchor", "anchored.parquet", TRAJECTORY_SCHEMA)
WORLD = Artifact("anchor", "world_trajectory.parquet", TRAJECTORY_SCHEMA)
ANCHOR_INFO = Artifact("anchor", "anchor.json", AnchorInfo)

if TYPE_CHECKING:
    from workers.compose.network import ComPoseNet


def pair_variances_of(pairs: pa.Table, observability: np.ndarray, params: ConfidenceParams) -> np.ndarray:
    """Each consecutive pair's error variance by cause (``workers.compose.confidence.pair_variances``) from
    compose's ``pairs.parquet`` and the per-frame ICP observability."""
    from workers.compose.confidence import pair_variances
    from workers.geometry.rotations import quat_to_matrix, rotation_angle

    obj_ok = pairs.column("obj_valid").to_numpy(zero_copy_only=False)
    hand_ok = pairs.column("hand_valid").to_numpy(zero_copy_only=False)
    r_obj = quat_to_matrix(column_array(pairs, "q_obj_xyzw", (4,)))
    r_hand = quat_to_matrix(column_array(pairs, "q_hand_xyzw", (4,)))
    cue_angle = np.where(obj_ok & hand_ok, np.degrees(rotation_angle(r_obj @ np.swapaxes(r_hand, -1, -2))), 0.0)
    pair_observability = np.minimum(observability[:-1], observability[1:])
    alpha = pairs.column("alpha").to_numpy()
    return pair_variances(obj_ok, hand_ok, alpha, cue_angle, pair_observability, params)


class AnchorParams(StageParams):
    every: int = Field(6, ge=0, description="re-anchor every K frames (0: off); K <= 6 keeps the window's gaps trained")
    gate: GateParams = GateParams()
    confidence: ConfidenceParams = ConfidenceParams()
    rotation_window: int = Field(5, ge=1, description="frames in the centred quaternion-averaging window (1: off)")
    translation_window: int = Field(5, ge=1, description="frames in the centred moving-average window (1: off)")
    object_cue: ObjectCueParams = ObjectCueParams()
    device: Device = Field("cpu", description="torch device of the anchor network pass")


class Anchor(Stage):
    name = "anchor"
    version = "4"
    inputs = (TRAJECTORY, PAIRS, INFO, *NETWORK_INPUTS)
    outputs = (FINAL, ANCHORED, WORLD, ANCHOR_INFO)
    Params = AnchorParams
    resources = Resources(num_cpus=1.0)
    params: AnchorParams

    def setup(self) -> None:
        self.models: dict[str, ComPoseNet] = {}

    def model_for(self, info: ComposeInfo) -> ComPoseNet:
        """The network compose ran (its checkpoint and weights digest), loaded once per worker."""
        from workers.compose.checkpoint import load_model
        from workers.devices import torch_device

        key = f"{info.checkpoint}|{info.weights_sha256}|{info.backbone_id}"
        if key not in self.models:
            self.models[key] = load_model(
                info.checkpoint, CHECKPOINT_KEY, torch_device(self.params.device), info.backbone_id
            )
        return self.models[key]

    def process(self, ctx: VideoContext) -> None:
        from workers.compose.confidence import doubtful_causes, frame_confidence, summarise
        from workers.compose.evidence import frame_evidence
        from workers.compose.inference import direct_rotations
        from workers.devices import torch_device
        from workers.geometry.anchoring import apply_corrections, full_correction, gate, segments
        from workers.geometry.rotations import matrix_to_quat, quat_to_matrix, rotation_angle
        from workers.geometry.smoothing import moving_average, smooth_quaternions

        p = self.params
        table = ctx.inputs.read_table(TRAJECTORY)
        info = ctx.inputs.read_json(INFO, ComposeInfo)
        rotations = quat_to_matrix(column_array(table, "quat_xyzw", (4,)))
        translations = column_array(table, "t_xyz_m", (3,))
        frame_index, source_frame_index, timestamp_s = (
            table.column(n).to_numpy() for n in ("frame_index", "source_frame_index", "timestamp_s")
        )
        valid = table.column("valid").to_numpy(zero_copy_only=False)

        model = self.model_for(info)
        inputs = read_video_inputs(
            ctx.inputs, model.config.crop_size, info.crop_margin, p.object_cue.min_points, model.config.cloud_points
        )
        per_frame = frame_evidence(inputs, turns=info.fill_blind_turns)
        variances = pair_variances_of(ctx.inputs.read_table(PAIRS), per_frame.observability, p.confidence)

        spans = segments(len(table), p.every)
        decisions: list[AnchorSegment] = []
        corrections: list[tuple[int, int, np.ndarray]] = []
        if spans:
            init = np.stack([rotations[e] @ rotations[s].T for s, e in spans])
            direct = direct_rotations(
                model,
                inputs,
                spans,
                init,
                p.object_cue,
                torch_device(p.device),
                per_frame,
                info.fill_blind_turns,
                info.rolling,
            )
            for k, (s, e) in enumerate(spans):
                if p.gate.enabled:
                    kept, weight, reason = gate(
                        init[k], direct.rotations[k], float(variances[s:e].sum()), direct.evidence[k], p.gate
                    )
                else:
                    kept, weight, reason = full_correction(init[k], direct.rotations[k]), 1.0, "applied in full"
                corrections.append((s, e, kept))
                decisions.append(
                    AnchorSegment(
                        start=s,
                        end=e,
                        proposed_deg=round(float(np.degrees(rotation_angle(direct.rotations[k] @ init[k].T))), 4),
                        applied_deg=round(float(np.degrees(np.linalg.norm(kept))), 4),
                        weight=round(weight, 4),
                        reason=reason,
                    )
                )
        anchored = apply_corrections(rotations, corrections)
        confidence = frame_confidence(variances, [(d.start, d.end, d.weight) for d in decisions], p.confidence)

        q_anchored = matrix_to_quat(anchored)
        ctx.output.write_table(
            ANCHORED, trajectory_table(frame_index, source_frame_index, timestamp_s, q_anchored, translations, valid)
        )
        q_final = smooth_quaternions(q_anchored, p.rotation_window)
        t_final = moving_average(translations, p.translation_window)
        final = trajectory_table(frame_index, source_frame_index, timestamp_s, q_final, t_final, valid)
        ctx.output.write_table(
            FINAL, with_confidence(final, confidence.sigma_deg, confidence.confidence, confidence.cause)
        )

        camera = read_camera_motion(ctx.inputs)
        moving = camera is not None
        r_world_cam = quat_to_matrix(camera[0]) if camera is not None else np.tile(np.eye(3), (len(table), 1, 1))
        t_world_cam = camera[1] if camera is not None else np.zeros((len(table), 3))
        r_final = quat_to_matrix(q_final)
        world_r = r_world_cam @ r_final
        world_t = np.einsum("tij,tj->ti", r_world_cam, t_final) + t_world_cam
        ctx.output.write_table(
            WORLD,
            trajectory_table(frame_index, source_frame_index, timestamp_s, matrix_to_quat(world_r), world_t, valid),
        )
        share, longest = summarise(confidence.confidence)
        ctx.output.write_json(
            ANCHOR_INFO,
            AnchorInfo(
                anchors=decisions,
                camera_poses=moving,
                confident_deg=p.confidence.confident_deg,
                confident_share=round(share, 4),
                longest_confident_frames=longest,
                cause_frames=dict(sorted(doubtful_causes(confidence.confidence, confidence.cause).items())),
            ),
        )
        ctx.frames = len(table)
