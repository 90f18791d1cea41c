"""The object cue where ICP cannot see: its turn about each axis the cloud does not show is the hand's.

ICP registers a sphere, a can about its spin or a mug with its handle hidden equally well at any turn
about the axes the cloud's shape does not pin down, so started from the identity it reports no turn
about them, whatever the object did. How much a cloud shows of a turn about each axis is measured
(``evidence.turn_information``: the eigen-decomposition of the point-to-plane normal equations over
rotation, in units of the cloud's spread), so the ICP rotation can be kept where it is seen and replaced
by the hand's where it is not, axis by axis, before the network blends the two cues. One scalar alpha
cannot do that: a can's tilt is seen by ICP while its spin is seen only by the hand.

With D = R_hand^T R_obj as a rotation vector d (in frame i's camera axes), the filled cue is
``R_hand Exp(W d)`` where ``W = V diag(w) V^T`` with V the source frame's turn axes and w_k going linearly
from 0 at ``BLIND_INFORMATION`` to 1 at ``VISIBLE_INFORMATION`` in log10 of the axis's eigenvalue. The
hand rotation is the uniform-weight Procrustes one (the network's learned joint weights are not known
before the network runs, and training and inference must see the same cue). The thresholds were chosen
on the selection corpora (docs/method.md).

It is a training recipe (``model.fill_blind_turns`` in a training config), recorded in the checkpoint: the
compose stage, and the anchor after it, fill blind turns exactly when the checkpoint was trained so.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

BLIND_INFORMATION = -1.9
"""log10 turn information at or below which ICP is blind about an axis (the hand's turn is used)."""
VISIBLE_INFORMATION = -1.3
"""log10 turn information at or above which ICP sees an axis fully (its own turn is kept)."""


def visible_turn_weights(values: np.ndarray) -> np.ndarray:
    """(..., 3) how much of a turn about each axis ICP sees, 0..1, for eigenvalues (..., 3)."""
    information = np.log10(np.maximum(values, 1e-12))
    return np.clip((information - BLIND_INFORMATION) / (VISIBLE_INFORMATION - BLIND_INFORMATION), 0.0, 1.0)


def fill_blind_turns(
    r_obj: np.ndarray,
    r_hand: np.ndarray,
    both: np.ndarray,
    values: np.ndarray,
    axes: np.ndarray,
) -> np.ndarray:
    """(P, 3, 3) object rotations with the hand's turn about each axis ICP cannot see, where ``both`` (P,)
    cues exist (elsewhere ``r_obj`` unchanged); ``values`` (P, 3) and ``axes`` (P, 3, 3) are each pair's
    source-frame turn information (``FrameEvidence.turn_values`` / ``turn_axes``)."""
    out = np.array(r_obj, dtype=np.float64, copy=True)
    rows = np.flatnonzero(both)
    if not len(rows):
        return out
    weights = visible_turn_weights(values[rows])
    v = axes[rows]
    w = np.einsum("pik,pk,pjk->pij", v, weights, v)
    hand = r_hand[rows]
    d = Rotation.from_matrix(np.swapaxes(hand, -1, -2) @ out[rows]).as_rotvec()
    out[rows] = hand @ Rotation.from_rotvec(np.einsum("pij,pj->pi", w, d)).as_matrix()
    return out


def filled_object_rotations(inputs, frames, pairs: list[tuple[int, int]], cues, enabled: bool = True) -> np.ndarray:
    """``fill_blind_turns`` for ``pairs`` of a video (``VideoInputs``), whose ICP results are ``cues``
    (``ObjectCues``) and per-frame evidence ``frames`` (``FrameEvidence`` computed with ``turns``); ICP's
    rotations unchanged when not ``enabled``."""
    from workers.compose.evidence import uniform_hand_rotations

    if not pairs:
        return np.zeros((0, 3, 3))
    if not enabled:
        return np.array(cues.rotations, dtype=np.float64, copy=True)
    if not frames.has_turns:
        raise ValueError("filling blind turns needs the per-frame turn information: frame_evidence(..., turns=True)")
    first = np.array([i for i, _ in pairs])
    second = np.array([j for _, j in pairs])
    r_hand = uniform_hand_rotations(inputs.joints_cam[first], inputs.joints_cam[second])
    both = cues.ok & inputs.hand_ok[first] & inputs.hand_ok[second]
    return fill_blind_turns(cues.rotations, r_hand, both, frames.turn_values[first], frames.turn_axes[first])
