"""The training objective of the paper's section 3.3, on three-frame windows a < b < c.

    L = L_rot + 10 L_trans + 1 L_cons + 1 L_smooth + 1 L_bound

- ``L_rot``: geodesic angle (radians) between each fused relative rotation R_uv and the ground
  truth's, over the pairs (a, b), (b, c), (a, c);
- ``L_trans``: L1 between the projections of the predicted and true translations in normalised
  image coordinates (x / z, y / z), which is independent of the point map's unknown scale;
- ``L_cons``: || log((R_bc R_ab)^T R_ac) ||, the angle of the loop (a, b, c);
- ``L_smooth``: || (t_c - t_b) / (c - b) - (t_b - t_a) / (b - a) ||, gap-normalised;
- ``L_bound``: max(0, ||delta_i|| - 0.5 sigma_i)^2, keeping the residual near the centroid.
Per window, ``L_rot`` sums over the three supervised pairs and ``L_trans`` / ``L_bound`` over the
three frames (the paper supervises "pairwise rotations over S" without saying how the pairs are
reduced; a sum keeps each supervised pair as strong as the single loop term ``L_cons``, whereas a
mean lets the loop term dominate and pull alpha toward the cue that is most self-consistent rather
than the one that is right). Every term is then averaged over the batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

PAIRS_ABC = ((0, 1), (1, 2), (0, 2))
DRIFT_PAIRS = ((0, 1), (1, 2))
"""The pairs of each three-frame window of a drift segment: consecutive frames, as at inference."""


@dataclass(frozen=True)
class LossWeights:
    trans: float = 10.0
    cons: float = 1.0
    smooth: float = 1.0
    bound: float = 1.0


def geodesic(r_a: torch.Tensor, r_b: torch.Tensor) -> torch.Tensor:
    """Angle (radians) of R_a^T R_b for (..., 3, 3) rotations, as atan2(sin, cos).

    Unlike acos of the trace, this has a finite gradient at zero angle and full precision near it.
    """
    m = r_a.transpose(-1, -2) @ r_b
    cos = (m.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0) / 2.0
    axis = torch.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], dim=-1)
    sin = torch.sqrt((axis * axis).sum(-1) + 1e-18) / 2.0
    return torch.atan2(sin, cos)


def drift_loss(steps: torch.Tensor, steps_gt: torch.Tensor) -> torch.Tensor:
    """Mean angle (radians) between the chained predicted and true rotations over segments of consecutive
    frames: the ARE of each segment, aligned at its first frame. ``steps``, ``steps_gt`` (B, L, 3, 3) are the
    relative rotations of the L consecutive pairs.

    Our addition to the paper's losses: its per-pair terms cannot tell a cue's bias (which accumulates
    along a trajectory) from its noise (which averages out), and weigh them alike; chained over a segment,
    bias costs what it costs the trajectory.
    """
    chained = torch.eye(3, dtype=steps.dtype, device=steps.device).expand(steps.shape[0], 3, 3)
    chained_gt = torch.eye(3, dtype=steps_gt.dtype, device=steps_gt.device).expand(steps.shape[0], 3, 3)
    errors = []
    for k in range(steps.shape[1]):
        chained = steps[:, k] @ chained
        chained_gt = steps_gt[:, k] @ chained_gt
        errors.append(geodesic(chained, chained_gt))
    return torch.stack(errors, dim=1).mean()


def projected(t: torch.Tensor) -> torch.Tensor:
    return t[..., :2] / t[..., 2:3].clamp_min(1e-6)


def compose_loss(r_fused, r_gt, t_pred, t_gt, delta, spread, frame_gaps, weights: LossWeights = LossWeights()):
    """Total loss and its terms for a batch of windows.

    r_fused, r_gt (B, 3, 3, 3): relative rotations of the pairs in ``PAIRS_ABC`` order;
    t_pred, t_gt (B, 3, 3): translations of a, b, c; delta (B, 3, 3); spread (B, 3);
    frame_gaps (B, 2): (b - a, c - b) in frames.
    """
    rot = geodesic(r_fused, r_gt).sum(-1).mean()
    trans = (projected(t_pred) - projected(t_gt)).abs().sum((-1, -2)).mean()
    loop = r_fused[:, 1] @ r_fused[:, 0]
    cons = geodesic(loop, r_fused[:, 2]).mean()
    gaps = frame_gaps.to(t_pred.dtype)
    velocity_ab = (t_pred[:, 1] - t_pred[:, 0]) / gaps[:, :1]
    velocity_bc = (t_pred[:, 2] - t_pred[:, 1]) / gaps[:, 1:]
    smooth = (velocity_bc - velocity_ab).norm(dim=-1).mean()
    bound = torch.relu(delta.norm(dim=-1) - 0.5 * spread).pow(2).sum(-1).mean()
    total = rot + weights.trans * trans + weights.cons * cons + weights.smooth * smooth + weights.bound * bound
    return total, {"rot": rot, "trans": trans, "cons": cons, "smooth": smooth, "bound": bound}
