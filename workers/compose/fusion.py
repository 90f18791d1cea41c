"""The network's geometric outputs: hand rotations by weighted Procrustes, SLERP fusion with the
object rotations, and translations as centroid plus residual (the appendix table's rows 5-1 to 5-3)."""

from __future__ import annotations

import torch

from workers.geometry.procrustes import weighted_procrustes
from workers.geometry.rotations import torch_matrix_to_quat, torch_quat_to_matrix, torch_slerp


def hand_rotations(joints_cam: torch.Tensor, weights: torch.Tensor, pairs) -> torch.Tensor:
    """(B, P, 3, 3) relative hand rotations R_hand_ij for joints (B, N, 21, 3) and weights (B, P, 21)."""
    batch, count = weights.shape[:2]
    first = [i for i, _ in pairs]
    second = [j for _, j in pairs]
    source = joints_cam[:, first].reshape(batch * count, -1, 3)
    target = joints_cam[:, second].reshape(batch * count, -1, 3)
    return weighted_procrustes(source, target, weights.reshape(batch * count, -1)).reshape(batch, count, 3, 3)


def fuse_rotations(r_obj: torch.Tensor, r_hand: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """SLERP(R_obj, R_hand, alpha) for (..., 3, 3) rotations and (...) alpha."""
    q_obj = torch_matrix_to_quat(r_obj)
    q_hand = torch_matrix_to_quat(r_hand)
    return torch_quat_to_matrix(torch_slerp(q_obj, q_hand, alpha))


def cue_alpha(alpha, obj_ok, hand_ok):
    """The weight of the hand cue actually used per pair: ``alpha`` where both cues exist, 1 where only the
    hand's, 0 where only the object's (and 0 where neither: the caller holds the rotation there)."""
    import numpy as np

    return np.where(obj_ok & hand_ok, alpha, np.where(hand_ok, 1.0, 0.0))


def fuse_cues(r_obj, obj_ok, r_hand, hand_ok, alpha, fallback):
    """Fused rotations with the rule for missing cues, for (P, 3, 3) numpy rotations.

    Both cues: SLERP with the network's alpha; one cue: that one alone (alpha recorded as 0 or 1);
    neither: ``fallback`` (P, 3, 3). Returns (fused rotations, the alpha used, R_hand with the
    identity where the hand cue is missing).
    """
    import numpy as np

    r_hand = np.where(hand_ok[:, None, None], r_hand, np.eye(3))
    used = cue_alpha(alpha, obj_ok, hand_ok)
    fused = fuse_rotations(torch.from_numpy(r_obj), torch.from_numpy(r_hand), torch.from_numpy(used)).numpy()
    neither = ~obj_ok & ~hand_ok
    fused[neither] = fallback[neither]
    return fused, used, r_hand


def translations(
    centroid: torch.Tensor, spread: torch.Tensor, delta_unit: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """t_i = c_i + delta_i with delta_i = sigma_i * the network's unit residual; returns (t, delta)."""
    delta = delta_unit * spread[..., None]
    return centroid + delta, delta
