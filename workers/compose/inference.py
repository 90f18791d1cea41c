"""ComPose over a whole video: sliding windows of N consecutive frames, one network call per batch
of windows, per-pair predictions averaged over the windows that contain the pair.

For each consecutive pair (i, i+1): R_obj by ICP (its turns about axes the cloud does not show taken
from the hand for a checkpoint trained so: ``workers.compose.blind_turns``), R_hand by weighted
Procrustes with the averaged joint weights, R_fused = SLERP(R_obj, R_hand, alpha). Where a cue is
missing the other is used alone (alpha is then recorded as 0 or 1); with neither the rotation is
held. Where the object rolls on the support plane, the fused rotation's turn about the rolling axis is
the one its travel gives (``workers.geometry.rolling``), whatever the cues and alpha said. Absolute
rotations chain from the first frame, ``R_(i+1) = R_fused_i R_i`` with ``R_0 = I``:
without an object template the object frame is the first frame's camera-aligned one (the metrics align rotations at
the first frame). Translations are ``c_i + delta_i``; frames without object points take the
linear interpolation of their neighbours and are marked invalid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from workers.compose.blind_turns import filled_object_rotations
from workers.compose.evidence import FEATURES, FrameEvidence, frame_evidence, pair_evidence, smooth_turn_information
from workers.compose.fusion import fuse_cues, hand_rotations
from workers.compose.inputs import VideoInputs
from workers.compose.network import ComPoseNet
from workers.compose.object_cue import ObjectCueParams, object_rotations
from workers.geometry.anchoring import DirectEvidence
from workers.geometry.rolling import (
    MIN_POINTS,
    RollingParams,
    Rolls,
    body_points,
    frames_needing_information,
    rolling_turns,
    with_rolled_turns,
)


@dataclass
class VideoPrediction:
    r_obj: np.ndarray  # (T-1, 3, 3) the object cue's (flow's or ICP's)
    r_obj_filled: np.ndarray  # (T-1, 3, 3) what is fused: the object cue, or with its blind turns filled (as trained)
    obj_ok: np.ndarray  # (T-1,)
    obj_from_flow: np.ndarray  # (T-1,) the object cue is flow's
    r_hand: np.ndarray  # (T-1, 3, 3)
    hand_ok: np.ndarray  # (T-1,)
    alpha: np.ndarray  # (T-1,) the weight of the hand cue actually used
    weights: np.ndarray  # (T-1, 21)
    r_fused: np.ndarray  # (T-1, 3, 3) with the rolling cue's turn where the object rolls
    rolls: Rolls  # the rolling cue of each pair
    rotations: np.ndarray  # (T, 3, 3) absolute, R_0 = I
    centroid: np.ndarray  # (T, 3)
    delta: np.ndarray  # (T, 3)
    translations: np.ndarray  # (T, 3)
    valid: np.ndarray  # (T,)


def window_tensors(
    inputs: VideoInputs, frames: np.ndarray, device: str = "cpu", pixels: bool = True
) -> dict[str, torch.Tensor]:
    """Network inputs for windows given as (B, N) frame positions of one video (without the crops and
    masks when ``pixels`` is False: the frames are then passed encoded, as ``frame_tokens``)."""
    centroid = np.nan_to_num(inputs.centroid[frames], nan=0.0)
    centroid[..., 2] = np.where(inputs.obj_ok[frames], centroid[..., 2], 1.0)
    offsets = inputs.frame_index[frames] - inputs.frame_index[frames[:, :1]]
    images = (
        {
            "images": torch.from_numpy(inputs.crops[frames]).to(device),
            "masks": torch.from_numpy(inputs.mask_crops[frames]).to(device),
        }
        if pixels
        else {"images": None, "masks": None}
    )
    return {
        "scene": torch.from_numpy(scene_points(inputs, frames)).to(device),
        **images,
        "offsets": torch.from_numpy(offsets.astype(np.float32)).to(device),
        "joints_uv": torch.from_numpy(inputs.joints_uv[frames].astype(np.float32)).to(device),
        "joints_cam": torch.from_numpy(inputs.joints_cam[frames]).to(device),
        "centroid": torch.from_numpy(centroid).to(device),
    }


def scene_points(inputs: VideoInputs, frames: np.ndarray) -> np.ndarray:
    """(B, N, C + 21, 5) the object-centred scene of each window frame: the object cloud sample and the
    hand joints, both centred on the object's centroid in units of its spread, each point flagged
    (is object, is hand); missing objects or hands are zero rows."""
    both = inputs.obj_ok[frames] & inputs.hand_ok[frames]
    spread = np.where(inputs.obj_ok[frames], inputs.spread[frames], 1.0)[..., None, None]
    centroid = np.nan_to_num(inputs.centroid[frames])[..., None, :]
    hand = np.where(both[..., None, None], (inputs.joints_cam[frames] - centroid) / spread, 0.0).astype(np.float32)
    cloud = inputs.object_cloud[frames]
    object_flags = np.zeros(cloud.shape[:-1] + (2,), np.float32)
    object_flags[..., 0] = inputs.obj_ok[frames][..., None]
    hand_flags = np.zeros(hand.shape[:-1] + (2,), np.float32)
    hand_flags[..., 1] = both[..., None]
    object_part = np.concatenate([cloud, object_flags], axis=-1)
    hand_part = np.concatenate([hand, hand_flags], axis=-1)
    return np.concatenate([object_part, hand_part], axis=-2).astype(np.float32)


def _interpolate(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    if valid.all():
        return values
    if not valid.any():
        return np.zeros_like(values)
    positions = np.arange(len(values))
    return np.stack([np.interp(positions, positions[valid], values[valid, k]) for k in range(values.shape[1])], axis=1)


def rolls_of(inputs: VideoInputs, pairs: list[tuple[int, int]], params: RollingParams) -> Rolls:
    """The rolling cue (``workers.geometry.rolling``) for ``pairs`` of a video, with the shape's turn
    information (``smooth_turn_information``) of each object's body (``body_points``) near the frames where it
    rests on the plane, the only frames the cue reads."""
    if not params.enabled:
        return Rolls.none(len(pairs))
    top, width = inputs.plane_tops
    needed = frames_needing_information(inputs.points, inputs.support_plane, params, tops=(top, width))
    information = np.full((len(inputs), 3, 3), np.nan)
    for k in np.flatnonzero(needed & inputs.obj_ok & np.isfinite(top)):
        body = body_points(np.asarray(inputs.points[k], np.float64), inputs.support_plane[k], top[k], params)
        if len(body) >= MIN_POINTS:
            rng = np.random.default_rng(k)
            values, axes = smooth_turn_information(body, body.mean(axis=0), float(inputs.spread[k]), rng)
            information[k] = axes @ np.diag(values) @ axes.T
    return rolling_turns(
        inputs.points,
        inputs.centroid,
        inputs.support_plane,
        information,
        inputs.camera_rotations,
        inputs.camera_translations,
        pairs,
        params,
        tops=(top, width),
    )


def encode_video(model: ComPoseNet, inputs: VideoInputs, batch_size: int = 32, device: str = "cpu") -> torch.Tensor:
    """(T, tokens, D) every frame's image tokens, each frame encoded once (``ComPoseNet.encode_frames``)."""
    parts = [
        model.encode_frames(
            torch.from_numpy(inputs.crops[k : k + batch_size]).to(device),
            torch.from_numpy(inputs.mask_crops[k : k + batch_size]).to(device),
        )
        for k in range(0, len(inputs), batch_size)
    ]
    return torch.cat(parts)


@torch.no_grad()
def predict_video(
    model: ComPoseNet,
    inputs: VideoInputs,
    window: int = 3,
    batch_size: int = 32,
    object_cue: ObjectCueParams = ObjectCueParams(),
    device: str = "cpu",
    residual: bool = True,
    fill_blind_turns: bool = False,
    rolling: RollingParams = RollingParams(),
) -> VideoPrediction:
    """The video's ComPose trajectory; ``residual`` False leaves the translation at the cloud's centroid
    (the network's residual is still returned, as ``delta``); ``fill_blind_turns``: as the checkpoint was
    trained (``workers.compose.blind_turns``); ``rolling``: the rolling cue's settings."""
    count = len(inputs)
    if count < 2:
        raise ValueError(f"ComPose needs at least 2 frames, got {count}")
    size = min(window, count)
    pairs_in_window = [(k, k + 1) for k in range(size - 1)]
    starts = np.arange(count - size + 1)
    consecutive = [(i, i + 1) for i in range(count - 1)]
    cues = object_rotations(inputs.points, consecutive, object_cue, grey=inputs.grey)
    per_frame = frame_evidence(inputs, turns=fill_blind_turns)
    r_obj_filled = filled_object_rotations(inputs, per_frame, consecutive, cues, fill_blind_turns)
    evidence = pair_evidence(inputs, per_frame, consecutive, cues) if model.config.evidence_features else None
    rolls = rolls_of(inputs, consecutive, rolling)
    tokens = encode_video(model, inputs, batch_size, device)
    alpha_sum = np.zeros(count - 1)
    weight_sum = np.zeros((count - 1, inputs.joints_cam.shape[1]))
    pair_hits = np.zeros(count - 1)
    delta_sum = np.zeros((count, 3))
    frame_hits = np.zeros(count)
    for begin in range(0, len(starts), batch_size):
        chunk = starts[begin : begin + batch_size]
        frames = chunk[:, None] + np.arange(size)[None, :]
        window_evidence = None if evidence is None else torch.from_numpy(evidence[frames[:, :-1]]).to(device)
        weights, alpha, delta_unit = model(
            **window_tensors(inputs, frames, device, pixels=False),
            pairs=pairs_in_window,
            evidence=window_evidence,
            frame_tokens=tokens[torch.from_numpy(frames)],
        )
        for row, start in enumerate(chunk):
            alpha_sum[start : start + size - 1] += alpha[row].double().cpu().numpy()
            weight_sum[start : start + size - 1] += weights[row].double().cpu().numpy()
            pair_hits[start : start + size - 1] += 1
            delta_sum[start : start + size] += delta_unit[row].double().cpu().numpy()
            frame_hits[start : start + size] += 1
    alpha = alpha_sum / pair_hits
    weights = weight_sum / pair_hits[:, None]

    r_obj, obj_pair_ok = cues.rotations, cues.ok
    joints = torch.from_numpy(inputs.joints_cam)
    r_hand = hand_rotations(joints[None], torch.from_numpy(weights)[None], consecutive)[0].numpy()
    hand_pair_ok = inputs.hand_ok[:-1] & inputs.hand_ok[1:]
    r_fused, used_alpha, r_hand = fuse_cues(
        r_obj_filled, obj_pair_ok, r_hand, hand_pair_ok, alpha, np.tile(np.eye(3), (count - 1, 1, 1))
    )
    r_fused = with_rolled_turns(r_fused, rolls)

    rotations = [np.eye(3)]
    for step in r_fused:
        rotations.append(step @ rotations[-1])
    spread = np.where(inputs.obj_ok, inputs.spread, 0.0)
    delta = np.where(inputs.obj_ok[:, None], delta_sum / frame_hits[:, None] * spread[:, None], 0.0)
    applied = delta if residual else 0.0
    translations = _interpolate(np.where(inputs.obj_ok[:, None], inputs.centroid + applied, 0.0), inputs.obj_ok)
    return VideoPrediction(
        r_obj=r_obj,
        r_obj_filled=r_obj_filled,
        obj_ok=obj_pair_ok,
        obj_from_flow=cues.from_flow,
        r_hand=r_hand,
        hand_ok=hand_pair_ok,
        alpha=used_alpha,
        weights=weights,
        r_fused=r_fused,
        rolls=rolls,
        rotations=np.stack(rotations),
        centroid=inputs.centroid,
        delta=delta,
        translations=translations,
        valid=inputs.obj_ok.copy(),
    )


@dataclass(frozen=True)
class DirectEstimates:
    """Each anchor span's directly estimated rotation and what supports it."""

    rotations: np.ndarray  # (S, 3, 3) fused, from the span's first frame to its last
    evidence: list[DirectEvidence]
    object_rotations: np.ndarray  # (S, 3, 3) ICP's alone (the identity where the object cue is missing)
    hand_rotations: np.ndarray  # (S, 3, 3) weighted Procrustes' alone (meaningless where the hand is missing)


@torch.no_grad()
def direct_rotations(
    model: ComPoseNet,
    inputs: VideoInputs,
    spans: list[tuple[int, int]],
    init: np.ndarray,
    object_cue: ObjectCueParams = ObjectCueParams(),
    device: str = "cpu",
    per_frame: FrameEvidence | None = None,
    fill_blind_turns: bool = False,
    rolling: RollingParams = RollingParams(),
) -> DirectEstimates:
    """Fused rotations from each span's first frame s to its last frame e, estimated directly (not chained):
    ICP between the two frames started from ``init`` (S, 3, 3) (with the hand's turn about the axes it cannot
    see where the checkpoint was trained so: ``fill_blind_turns``), weighted Procrustes between their joints,
    fused by the network on the window (s, (s + e) / 2, e); ``init`` where neither cue exists; the turn about
    the rolling axis from the object's travel over the span where it rolls (``rolling``, as compose ran it).
    With each, its evidence (``workers.compose.evidence``; ``per_frame`` when already computed) for the
    anchor's gate."""
    frames = np.array([[s, (s + e) // 2, e] for s, e in spans])
    cues = object_rotations(inputs.points, spans, object_cue, init=init, grey=inputs.grey)
    r_obj, obj_ok = cues.rotations, cues.ok
    per_frame = per_frame if per_frame is not None else frame_evidence(inputs, turns=fill_blind_turns)
    features = pair_evidence(inputs, per_frame, spans, cues)
    r_obj_filled = filled_object_rotations(inputs, per_frame, spans, cues, fill_blind_turns)
    evidence = torch.from_numpy(features[:, None]).to(device) if model.config.evidence_features else None
    weights, alpha, _ = model(**window_tensors(inputs, frames, device), pairs=[(0, 2)], evidence=evidence)
    joints = torch.from_numpy(inputs.joints_cam[frames])
    r_hand = hand_rotations(joints, weights.double().cpu(), [(0, 2)])[:, 0].numpy()
    hand_ok = inputs.hand_ok[frames[:, 0]] & inputs.hand_ok[frames[:, 2]]
    fused, used, _ = fuse_cues(r_obj_filled, obj_ok, r_hand, hand_ok, alpha[:, 0].double().cpu().numpy(), init)
    fused = with_rolled_turns(fused, rolls_of(inputs, spans, rolling))
    column = {name: features[:, k] for k, name in enumerate(FEATURES)}
    evidence_of = []
    for k, (s, e) in enumerate(spans):
        blind = s if per_frame.observability[s] <= per_frame.observability[e] else e
        evidence_of.append(
            DirectEvidence(
                object_ok=bool(obj_ok[k]),
                hand_ok=bool(hand_ok[k]),
                icp_fitness=float(column["icp_fitness"][k]),
                icp_residual=float(column["icp_residual"][k]),
                alpha=float(used[k]),
                observability=float(column["observability"][k]),
                blind_axis=per_frame.blind_axis[blind] if obj_ok[k] else None,
                cue_angle_deg=float(np.degrees(column["cue_angle"][k])),
                articulation=float(column["articulation"][k]),
            )
        )
    return DirectEstimates(fused, evidence_of, r_obj, r_hand)
