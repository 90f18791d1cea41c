"""Explicit per-pair evidence of how far each rotation cue can be trusted: an input of the alpha head.

This is our addition to the paper (whose heads see only DINOv2 features): measured evidence carries
over to unseen objects and motions, where capacity learnt from a hundred synthetic clips does not.
Every feature is computed from the perception outputs before the network and is scale-free (point
maps are metric only up to a per-video scale; image distances are divided by the hand's size in the
image), so it means the same at any resolution and scale. Per pair (i, j), in ``FEATURES`` order:

- ``object_ok``, ``hand_ok``: the cue exists for the pair;
- ``icp_fitness``: share of source points the object cue matched (flow: with a consistent correspondence;
  ICP: within its threshold); ``icp_residual``: its residual in units of the cloud's radius (flow: the
  median after the robust fit; ICP: the inlier RMSE), high for a bad fit or a mask that leaks onto the
  hand or background (the names are ICP's, from before the flow cue);
- ``observability``: how well ICP can see the cloud turn about its least visible axis (low for a sphere,
  a can or a bottle, whose spin leaves the cloud unchanged), the lower of the two frames;
- ``points``: log of the smaller cloud's point count over log 5000;
- ``area_change``: |log| of the ratio of the two mask areas (occlusion, a mask losing the object);
- ``contact``: share of the fingertips on the object's mask, the lower of the two frames (no contact:
  the hand does not move the object, so its rotation says nothing about it);
- ``articulation``: RMS joint residual of the uniform-weight Procrustes fit, in hand sizes (fingers
  moving rather than the hand turning);
- ``cue_angle``: angle between the object cue's rotation and the uniform-weight hand rotation (radians);
  ``object_angle``, ``hand_angle``: how far each cue says the object turned;
- ``relative_motion``: image motion of the object's centroid relative to the wrist's, in hand sizes
  (0: they move together, as when held rigidly; large: the hand moves over a still object, or the
  object tips or rolls in the hand);
- ``gap``: frames from i to j, over 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workers.compose.inputs import VideoInputs
from workers.compose.object_cue import ObjectCues
from workers.geometry.camera import project
from workers.geometry.hand import FINGERTIPS, hand_scale

FEATURES = (
    "object_ok",
    "hand_ok",
    "icp_fitness",
    "icp_residual",
    "observability",
    "points",
    "area_change",
    "contact",
    "articulation",
    "cue_angle",
    "object_angle",
    "hand_angle",
    "relative_motion",
    "gap",
)
OBSERVABILITY_POINTS = 400
SMOOTH_NEIGHBOURS = 30
CONTACT_GROW = 2
"""Crop pixels a fingertip may lie off the mask and still touch it (masks end at the visible boundary)."""


@dataclass(frozen=True)
class FrameEvidence:
    """The per-frame quantities the pair features are made of."""

    observability: np.ndarray  # (T,) how well ICP can see the cloud turn about its least visible axis, 0..1
    blind_axis: np.ndarray  # (T, 3) that axis, a unit vector in the camera frame (zero without object points)
    turn_values: np.ndarray  # (T, 3) ``turn_information``'s smooth-normal eigenvalues, ascending (0: not computed)
    turn_axes: np.ndarray  # (T, 3, 3) their axes as columns, camera frame (identity: not computed)
    has_turns: bool  # whether turn_values / turn_axes were computed (``frame_evidence(..., turns=True)``)
    points: np.ndarray  # (T,) cloud sizes
    area: np.ndarray  # (T,) mask areas in pixels
    contact: np.ndarray  # (T,) share of fingertips on the mask
    centroid_px: np.ndarray  # (T, 2) the object's centroid projected (NaN without object points)
    wrist_px: np.ndarray  # (T, 2) (NaN without a hand)
    hand_px: np.ndarray  # (T,) wrist-to-fingertips distance in pixels (NaN without a hand)


def rotation_observability(cloud: np.ndarray, centroid: np.ndarray, spread: float, rng: np.random.Generator) -> float:
    """How well ICP can see the cloud turn about its least visible axis, in [0, 1] (about 0.4 for a sphere or
    a can's spin, near 1 for a box or a mug with its handle in view): the smallest eigenvalue of
    ``turn_information`` (normals from 12 neighbours) mapped as log10 from 1e-4 (0) to 1e-1 (1)."""
    (values, _), _ = turn_information(cloud, centroid, spread, rng)
    return _observability(values)


def _observability(values: np.ndarray) -> float:
    return float(np.clip((np.log10(max(float(values[0]), 1e-6)) + 4.0) / 3.0, 0.0, 1.0))


def turn_information(
    cloud: np.ndarray, centroid: np.ndarray, spread: float, rng: np.random.Generator, smooth: bool = False
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray] | None]:
    """How much a small turn of the cloud about each axis changes ICP's point-to-plane residual: the
    eigenvalues (ascending) and eigenvectors (columns, camera frame) of the fit's normal equations over
    rotation, with translation eliminated (Schur complement), for the centred cloud in units of its
    spread. With normals from 12 neighbours (the ``observability`` feature's) and, when ``smooth``, also
    from ``SMOOTH_NEIGHBOURS`` (less noisy normals: on a sphere or a can's side they stay radial, so its
    blind turns give clearly small eigenvalues; ``workers.compose.blind_turns`` uses these), from one
    neighbour search."""
    found = _turn_information(cloud, centroid, spread, rng, (12, SMOOTH_NEIGHBOURS) if smooth else (12,))
    return found[0], found[1] if smooth else None


def smooth_turn_information(
    cloud: np.ndarray, centroid: np.ndarray, spread: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``turn_information``'s smooth-normal eigenvalues and axes alone (the rolling cue's shape test)."""
    return _turn_information(cloud, centroid, spread, rng, (SMOOTH_NEIGHBOURS,))[0]


def _turn_information(
    cloud: np.ndarray, centroid: np.ndarray, spread: float, rng: np.random.Generator, counts: tuple[int, ...]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The turn information with normals from each of ``counts`` neighbours, from one neighbour search."""
    from scipy.spatial import cKDTree

    if len(cloud) > OBSERVABILITY_POINTS:
        cloud = cloud[rng.choice(len(cloud), OBSERVABILITY_POINTS, replace=False)]
    points = (np.asarray(cloud, np.float64) - centroid) / spread
    _, neighbours = cKDTree(points).query(points, k=min(max(counts), len(points)))

    def information(count: int) -> tuple[np.ndarray, np.ndarray]:
        near = points[neighbours[:, :count]]
        local = near - near.mean(axis=1, keepdims=True)
        normals = np.linalg.eigh(np.einsum("nki,nkj->nij", local, local))[1][:, :, 0]
        jacobian = np.concatenate([np.cross(points, normals), normals], axis=1)
        h = jacobian.T @ jacobian / len(points)
        rotation = h[:3, :3] - h[:3, 3:] @ np.linalg.pinv(h[3:, 3:], rcond=1e-6) @ h[3:, :3]
        return np.linalg.eigh(rotation)

    return [information(count) for count in counts]


def frame_evidence(inputs: VideoInputs, turns: bool = False) -> FrameEvidence:
    """The per-frame quantities; ``turns``: also ``turn_values`` / ``turn_axes`` (for filling blind turns)."""
    count = len(inputs)
    rng = np.random.default_rng(0)
    observability = np.zeros(count)
    blind_axis = np.zeros((count, 3))
    turn_values = np.zeros((count, 3))
    turn_axes = np.tile(np.eye(3), (count, 1, 1))
    for k in np.flatnonzero(inputs.obj_ok):
        (values, axes), smooth = turn_information(
            inputs.points[k], inputs.centroid[k], float(inputs.spread[k]), rng, turns
        )
        observability[k], blind_axis[k] = _observability(values), axes[:, 0]
        if smooth is not None:
            turn_values[k], turn_axes[k] = smooth
    size = inputs.mask_crops.shape[-1]
    grown = _grow(inputs.mask_crops > 0.5, CONTACT_GROW)
    tips = np.clip(np.round((inputs.joints_uv[:, list(FINGERTIPS)] + 1.0) * size / 2.0).astype(int), 0, size - 1)
    on_mask = grown[np.arange(count)[:, None], tips[..., 1], tips[..., 0]]
    contact = np.where(inputs.hand_ok, on_mask.mean(axis=1), 0.0)
    centroid_px = np.where(
        inputs.obj_ok[:, None], project(np.nan_to_num(inputs.centroid, nan=1.0), inputs.intrinsics), np.nan
    )
    hands = inputs.joints_px
    wrist_px = np.where(inputs.hand_ok[:, None], hands[:, 0], np.nan)
    hand_px = np.array([hand_scale(hands[k]) if inputs.hand_ok[k] else np.nan for k in range(count)])
    return FrameEvidence(
        observability,
        blind_axis,
        turn_values,
        turn_axes,
        turns,
        np.array([len(p) for p in inputs.points], np.float64),
        inputs.mask_area.astype(np.float64),
        contact,
        centroid_px,
        wrist_px,
        hand_px,
    )


def _grow(masks: np.ndarray, radius: int) -> np.ndarray:
    """(T, S, S) bool masks grown by ``radius`` pixels (a square max filter)."""
    from scipy.ndimage import maximum_filter

    return maximum_filter(masks, size=(1, 2 * radius + 1, 2 * radius + 1))


def _angle(r: np.ndarray) -> np.ndarray:
    from workers.geometry.rotations import rotation_angle

    return rotation_angle(r)


def uniform_hand_rotations(joints_i: np.ndarray, joints_j: np.ndarray) -> np.ndarray:
    """(P, 3, 3) Procrustes rotations of (P, 21, 3) joints onto (P, 21, 3) joints, every joint weighted alike."""
    import torch

    from workers.geometry.procrustes import weighted_procrustes

    return weighted_procrustes(torch.from_numpy(joints_i), torch.from_numpy(joints_j)).numpy()


def pair_evidence(
    inputs: VideoInputs, frames: FrameEvidence, pairs: list[tuple[int, int]], cues: ObjectCues
) -> np.ndarray:
    """(P, len(FEATURES)) float32 evidence for ``pairs``, whose ICP results are ``cues`` (in the same order)."""
    if not pairs:
        return np.zeros((0, len(FEATURES)), np.float32)
    first = np.array([i for i, _ in pairs])
    second = np.array([j for _, j in pairs])
    obj_ok = cues.ok
    hand_ok = inputs.hand_ok[first] & inputs.hand_ok[second]
    joints_i, joints_j = inputs.joints_cam[first], inputs.joints_cam[second]
    r_hand = uniform_hand_rotations(joints_i, joints_j)
    rel_i = joints_i - joints_i[:, :1]
    rel_j = joints_j - joints_j[:, :1]
    size = np.maximum(np.linalg.norm(rel_i, axis=-1).mean(axis=-1), 1e-6)
    articulation = (
        np.sqrt((np.linalg.norm(rel_i @ np.swapaxes(r_hand, -1, -2) - rel_j, axis=-1) ** 2).mean(axis=-1)) / size
    )
    moved = (frames.centroid_px[second] - frames.centroid_px[first]) - (
        frames.wrist_px[second] - frames.wrist_px[first]
    )
    px_i, px_j = frames.hand_px[first], frames.hand_px[second]
    hand_px = np.where(np.isnan(px_i), px_j, np.where(np.isnan(px_j), px_i, (px_i + px_j) / 2.0))
    relative_motion = np.linalg.norm(moved, axis=-1) / np.maximum(np.nan_to_num(hand_px, nan=1.0), 1.0)
    area_i, area_j = frames.area[first], frames.area[second]
    area_change = np.abs(np.log(np.maximum(area_j, 1.0) / np.maximum(area_i, 1.0)))
    both = obj_ok & hand_ok
    columns = {
        "object_ok": obj_ok.astype(float),
        "hand_ok": hand_ok.astype(float),
        "icp_fitness": np.where(obj_ok, cues.fitness, 0.0),
        "icp_residual": np.where(obj_ok, np.minimum(cues.rmse_ratio, 1.0), 1.0),
        "observability": np.where(obj_ok, np.minimum(frames.observability[first], frames.observability[second]), 0.0),
        "points": np.log(np.maximum(np.minimum(frames.points[first], frames.points[second]), 1.0)) / np.log(5000.0),
        "area_change": np.minimum(area_change, 3.0),
        "contact": np.where(hand_ok, np.minimum(frames.contact[first], frames.contact[second]), 0.0),
        "articulation": np.where(hand_ok, np.minimum(articulation, 1.0), 0.0),
        "cue_angle": np.where(both, _angle(np.swapaxes(cues.rotations, -1, -2) @ r_hand), 0.0),
        "object_angle": np.where(obj_ok, _angle(cues.rotations), 0.0),
        "hand_angle": np.where(hand_ok, _angle(r_hand), 0.0),
        "relative_motion": np.where(both, np.minimum(np.nan_to_num(relative_motion), 3.0), 0.0),
        "gap": (second - first) / 4.0,
    }
    return np.stack([columns[name] for name in FEATURES], axis=1).astype(np.float32)
