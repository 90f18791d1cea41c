"""Weighted Procrustes for the relative hand rotation (the paper's Eq. for R_hand).

    H = sum_l w_l (J_l,i - J_anchor,i)(J_l,j - J_anchor,j)^T,   U S V^T = SVD(H),   R = V D U^T

with D = diag(1, 1, sign det(V U^T)) fixing reflections; R maps frame-i joints onto frame-j joints
(``J_j - anchor_j ~= R (J_i - anchor_i)``). The anchor is the wrist (joint 0).

Batched, differentiable, and stable on degenerate input: weights are normalised (all-zero weights
fall back to uniform), and a tiny anisotropic term ``eps * ||H|| * diag(3, 2, 1)`` keeps the
singular values of H distinct, so the SVD gradient stays finite for collinear joints and the
result tends to the identity when there is no rotational evidence at all. On well-posed input
that term moves the rotation by about 1e-9 of the ratio of the largest to the smallest singular
value of H, far below any joint noise.
"""

from __future__ import annotations

WRIST = 0
_JITTER = 1e-9


def weighted_procrustes(joints_i, joints_j, weights=None, anchor: int = WRIST):
    """Rotations (B, 3, 3) that best map ``joints_i`` (B, J, 3) onto ``joints_j`` (B, J, 3).

    ``weights`` (B, J) are non-negative per-joint weights (None: uniform). Computed in float64
    and returned in the input dtype.
    """
    import torch

    dtype = joints_i.dtype
    p = joints_i.double() - joints_i.double()[:, anchor : anchor + 1]
    q = joints_j.double() - joints_j.double()[:, anchor : anchor + 1]
    batch, count = p.shape[:2]
    if weights is None:
        w = torch.full((batch, count), 1.0 / count, dtype=torch.float64, device=p.device)
    else:
        w = weights.double().clamp_min(0.0)
        total = w.sum(-1, keepdim=True)
        w = torch.where(total > 0, w / total.clamp_min(1e-300), torch.full_like(w, 1.0 / count))
    h = torch.einsum("bl,bli,blj->bij", w, p, q)
    scale = h.flatten(1).norm(dim=-1).clamp_min(1e-12)[:, None, None]
    jitter = torch.diag(torch.tensor([3.0, 2.0, 1.0], dtype=torch.float64, device=p.device))
    h = h + _JITTER * scale * jitter
    u, _, vh = torch.linalg.svd(h)
    v = vh.transpose(-1, -2)
    det = torch.linalg.det(v @ u.transpose(-1, -2))
    d = torch.ones(batch, 3, dtype=torch.float64, device=p.device)
    d = torch.cat([d[:, :2], torch.sign(det).unsqueeze(-1) + (det == 0).double().unsqueeze(-1)], dim=-1)
    rotation = v @ torch.diag_embed(d) @ u.transpose(-1, -2)
    return rotation.to(dtype)
