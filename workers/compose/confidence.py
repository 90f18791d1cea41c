"""How far each frame's rotation can be trusted: an error scale from the cues' evidence, and the cue that drives it.

Every consecutive pair adds an error variance to the chained rotation, set by what supports it: both
cues agreeing (``both_deg``), their disagreement (a share of the angle between them), one cue alone
(``object_only_deg`` / ``hand_only_deg``), ICP driving the estimate about an axis it cannot see
(``blind_deg``), or neither cue, the rotation held (``held_deg``). Rotations are compared with the first
frame's (as the metrics align them), so the variance accumulates from frame 0. An anchor segment whose
correction was applied with weight w keeps (1 - w) of its chained variance V at its end; a frame inside it,
a share f of the way in variance, gets f^2 (1 - w) V plus the bridge f (1 - f) V (a random walk pinned at
both ends). A rejected anchor's segment keeps all of V and is attributed to ``anchor rejected``.

``sigma_deg`` is the predicted absolute rotation error; ``confidence = 1 / (1 + (sigma / confident_deg)^2)``
is 0.5 where the predicted error reaches ``confident_deg``. Each frame names the cause with the largest
share of its variance (``CAUSES``). The defaults are calibrated on the selection corpora
(``bench/anchor_segments.py``; docs/method.md), never on test data.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

CAUSES = ("drift", "mask lost", "hand absent", "ICP degenerate", "cues disagree", "anchor rejected")
"""Why a frame's error grows: ``drift`` (both cues, agreeing), the object cue missing (``mask lost``), the hand
cue missing (``hand absent``), ICP unable to see one axis, the two cues disagreeing, an anchor rejected."""
DRIFT, MASK_LOST, HAND_ABSENT, ICP_DEGENERATE, CUES_DISAGREE, ANCHOR_REJECTED = range(len(CAUSES))
CONFIDENT = 0.5
"""A frame is confident when its confidence is at least this (its predicted error at most ``confident_deg``)."""


class ConfidenceParams(BaseModel):
    """The per-pair error model behind the confidence (deg; calibrated on the selection corpora)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    both_deg: float = Field(2.0, gt=0, description="per-pair error with both cues agreeing")
    disagreement: float = Field(0.25, ge=0, description="share of the angle between the two cues counted as error")
    object_only_deg: float = Field(2.9, gt=0, description="per-pair error of ICP alone (no hand)")
    hand_only_deg: float = Field(4.4, gt=0, description="per-pair error of the hand alone (no object points)")
    held_deg: float = Field(4.0, gt=0, description="per-pair error with neither cue (the rotation is held)")
    blind_deg: float = Field(6.0, ge=0, description="added where ICP drives the estimate and is blind about one axis")
    min_observability: float = Field(0.6, ge=0, le=1, description="below this ICP is blind about one axis")
    confident_deg: float = Field(6.0, gt=0, description="predicted absolute rotation error at which confidence is 0.5")


def pair_variances(
    obj_ok: np.ndarray,
    hand_ok: np.ndarray,
    alpha: np.ndarray,
    cue_angle_deg: np.ndarray,
    observability: np.ndarray,
    params: ConfidenceParams = ConfidenceParams(),
) -> np.ndarray:
    """(P, len(CAUSES)) per-pair error variance (deg^2), split by cause."""
    out = np.zeros((len(obj_ok), len(CAUSES)))
    both = obj_ok & hand_ok
    out[both, DRIFT] = params.both_deg**2
    out[both, CUES_DISAGREE] = (params.disagreement * cue_angle_deg[both]) ** 2
    out[obj_ok & ~hand_ok, HAND_ABSENT] = params.object_only_deg**2
    out[~obj_ok & hand_ok, MASK_LOST] = params.hand_only_deg**2
    out[~obj_ok & ~hand_ok, MASK_LOST] = params.held_deg**2
    blind = obj_ok & (observability < params.min_observability)
    out[blind, ICP_DEGENERATE] = ((1.0 - alpha[blind]) * params.blind_deg) ** 2
    return out


@dataclass(frozen=True)
class FrameConfidence:
    sigma_deg: np.ndarray  # (T,) predicted absolute rotation error
    confidence: np.ndarray  # (T,) 0..1
    cause: list[str]  # (T,) what drives the error ("" at frame 0)


def frame_confidence(
    variances: np.ndarray,
    spans: list[tuple[int, int, float]],
    params: ConfidenceParams = ConfidenceParams(),
) -> FrameConfidence:
    """Accumulate ``variances`` (T - 1 pairs, by cause) over the frames; ``spans`` are the anchor segments
    (start, end, weight applied: 0 for a rejected anchor), in time order, not overlapping."""
    frames = len(variances) + 1
    total = np.zeros((frames, len(CAUSES)))
    anchored = {s: (e, w) for s, e, w in spans}
    k = 0
    while k < frames - 1:
        end, weight = anchored.get(k, (k + 1, None))
        chained = np.cumsum(variances[k:end], axis=0)  # (n, causes): frames k+1..end
        if weight is None:
            total[k + 1 : end + 1] = total[k] + chained
        else:
            whole = chained[-1]
            if weight <= 0.0:
                rejected = np.zeros_like(chained)
                rejected[:, ANCHOR_REJECTED] = chained.sum(axis=1)
                total[k + 1 : end + 1] = total[k] + rejected
            else:
                share = chained.sum(axis=1, keepdims=True) / max(float(whole.sum()), 1e-12)
                bridge = chained * (1.0 - share)  # a walk pinned at both ends
                total[k + 1 : end + 1] = total[k] + share**2 * (1.0 - weight) * whole + bridge
        k = end
    sigma = np.sqrt(total.sum(axis=1))
    confidence = 1.0 / (1.0 + (sigma / params.confident_deg) ** 2)
    cause = [""] + [CAUSES[int(np.argmax(row))] for row in total[1:]]
    return FrameConfidence(sigma, confidence, cause)


def longest_run(confidence: np.ndarray, threshold: float = CONFIDENT) -> tuple[int, int]:
    """[start, stop) of the longest run of frames with confidence >= ``threshold`` (the first one on a tie)."""
    best, start = (0, 0), None
    for k, good in enumerate(np.append(np.asarray(confidence) >= threshold, False)):
        if good and start is None:
            start = k
        elif not good and start is not None:
            if k - start > best[1] - best[0]:
                best = (start, k)
            start = None
    return best


def summarise(confidence: np.ndarray, threshold: float = CONFIDENT) -> tuple[float, int]:
    """(share of frames at or above ``threshold``, the length of the longest run of such frames)."""
    start, stop = longest_run(confidence, threshold)
    return float((np.asarray(confidence) >= threshold).mean()) if len(confidence) else 0.0, stop - start


def doubtful_causes(confidence: np.ndarray, causes: list[str], threshold: float = CONFIDENT) -> dict[str, int]:
    """Frames below ``threshold`` by the cause that drives their error, the most frequent first."""
    counts = Counter(c for c, v in zip(causes, confidence) if v < threshold)
    return dict(counts.most_common())
