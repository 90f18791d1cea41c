"""Periodic re-anchoring of a chained rotation trajectory (the paper's drift correction).

Chained relative rotations drift. Every K frames a direct estimate D of the rotation from the
segment's first frame s to its last frame e replaces the chained one, and the correction
Q = D (R_e R_s^T)^T is spread over the segment by SLERP from the identity, so frame s + k gets
the fraction k / (e - s) of it and the trajectory has no jumps:

    R'_(s+k) = slerp(I, Q, k / (e - s)) (R_(s+k) R_s^T) R'_s

Rotations act in the camera frame (``R_j = R_ij R_i``), as everywhere in this project.

A direct estimate is evidence, not truth: ``gate`` decides how much of each correction to apply from
what supports it (see its docstring), and ``apply_corrections`` spreads what was kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.spatial.transform import Rotation


def segments(length: int, every: int) -> list[tuple[int, int]]:
    """(start, end) frame pairs every ``every`` frames; the last one ends at the last frame."""
    if every <= 0 or length < 2:
        return []
    return [(s, min(s + every, length - 1)) for s in range(0, length - 1, every)]


@dataclass(frozen=True)
class DirectEvidence:
    """What supports a direct estimate of a segment's rotation."""

    object_ok: bool
    hand_ok: bool
    icp_fitness: float  # share of points ICP matched (0 without the object cue)
    icp_residual: float  # ICP's inlier RMSE over the cloud's radius (1 without the object cue)
    alpha: float  # the weight of the hand cue in the fused estimate
    observability: float  # how well ICP sees the object turn about its least visible axis, 0..1
    blind_axis: np.ndarray | None  # that axis (camera frame; None without the object cue)
    cue_angle_deg: float  # angle between the two cues' rotations (0 unless both exist)
    articulation: float  # the hand's non-rigid residual, in hand sizes


class GateParams(BaseModel):
    """How the anchor weighs a direct estimate against the chained one (``gate``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(True, description="weigh each correction by its evidence (false: apply each in full)")
    direct_deg: float = Field(
        3.0, gt=0, description="error of a well-supported direct estimate (ICP matching every point, or the hand)"
    )
    disagreement: float = Field(
        0.0, ge=0, description="share of the angle between the direct estimate's two cues counted as its error"
    )
    reject_sigma: float = Field(
        3.0, gt=0, description="a correction beyond this many combined standard deviations is rejected"
    )
    min_observability: float = Field(
        0.6, ge=0, le=1, description="below this ICP cannot see one axis: that part of a correction is not applied"
    )


def gate(
    chained: np.ndarray,
    direct: np.ndarray,
    chained_variance: float,
    evidence: DirectEvidence,
    params: GateParams = GateParams(),
) -> tuple[np.ndarray, float, str]:
    """The part of the correction ``direct chained^T`` to apply (a rotation vector), the weight given, and why.

    The chained and the direct estimate are two measurements of the segment's rotation: the chained one's
    error variance is ``chained_variance`` (deg^2: what its pairs' evidence allows,
    ``workers.compose.confidence``), the direct one's comes from its own evidence (``direct_deg`` over
    ICP's fitness, the hand's share of the fusion counting as fully matched; plus a share of the two cues'
    disagreement). The correction is applied in proportion (the variance-weighted mean of the two), except:
    the part about an axis ICP cannot see (a symmetric object's spin) is dropped as far as ICP drives the
    estimate; a correction beyond ``reject_sigma`` combined standard deviations is rejected as a wrong direct
    estimate (ICP locked onto a turned copy); with no cue at all nothing is applied.
    """
    proposed = Rotation.from_matrix(direct @ chained.T).as_rotvec()
    if not (evidence.object_ok or evidence.hand_ok):
        return np.zeros(3), 0.0, "rejected: no cue in the direct estimate"
    kept = proposed.copy()
    reason = "applied"
    if evidence.object_ok and evidence.blind_axis is not None and evidence.observability < params.min_observability:
        axis = evidence.blind_axis / max(float(np.linalg.norm(evidence.blind_axis)), 1e-12)
        kept = kept - (1.0 - evidence.alpha) * (kept @ axis) * axis
        reason = "applied without the turn ICP cannot see"
    support = evidence.alpha + (1.0 - evidence.alpha) * (evidence.icp_fitness if evidence.object_ok else 0.0)
    disagreement = params.disagreement * evidence.cue_angle_deg
    direct_variance = (params.direct_deg / max(0.25, support)) ** 2 + disagreement**2
    variance = max(chained_variance, 1e-9)
    limit = params.reject_sigma * float(np.sqrt(variance + direct_variance))
    angle = float(np.degrees(np.linalg.norm(kept)))
    if angle > limit:
        return np.zeros(3), 0.0, f"rejected: {angle:.1f} deg is beyond the {limit:.1f} deg its evidence allows"
    weight = variance / (variance + direct_variance)
    return weight * kept, float(weight), reason


def full_correction(chained: np.ndarray, direct: np.ndarray) -> np.ndarray:
    """The whole correction ``direct chained^T`` as a rotation vector (the paper's anchor, ungated)."""
    return Rotation.from_matrix(direct @ chained.T).as_rotvec()


def apply_corrections(rotations: np.ndarray, corrections: list[tuple[int, int, np.ndarray]]) -> np.ndarray:
    """(T, 3, 3) rotations with each segment's correction (a rotation vector) spread over it by SLERP from the
    identity; ``corrections`` are (start, end, rotvec), in time order and not overlapping."""
    r = np.asarray(rotations, dtype=np.float64)
    out = r.copy()
    done = 0
    for start, end, correction in corrections:
        if start < done or end <= start:
            raise ValueError(f"anchors must be ordered and non-overlapping; got ({start}, {end}) after frame {done}")
        for k in range(done + 1, start + 1):
            out[k] = r[k] @ r[done].T @ out[done]
        for k in range(start + 1, end + 1):
            fraction = (k - start) / (end - start)
            out[k] = Rotation.from_rotvec(fraction * correction).as_matrix() @ r[k] @ r[start].T @ out[start]
        done = end
    for k in range(done + 1, len(r)):
        out[k] = r[k] @ r[done].T @ out[done]
    return out


def reanchor(rotations: np.ndarray, anchors: list[tuple[int, int, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Corrected (T, 3, 3) rotations with every correction applied in full, and each one's angle (radians).

    ``anchors`` are (start, end, D) with D the direct rotation from frame start to frame end,
    in time order and not overlapping (they may share end and start frames).
    """
    r = np.asarray(rotations, dtype=np.float64)
    corrections = [(s, e, full_correction(r[e] @ r[s].T, d)) for s, e, d in anchors]
    return apply_corrections(r, corrections), np.array([float(np.linalg.norm(c)) for _, _, c in corrections])
