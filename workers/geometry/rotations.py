"""Quaternions (xyzw), rotation matrices, SLERP and geodesic angles, in numpy and in torch.

The torch versions are differentiable and batched: the network is trained through them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

SMALL_ANGLE = 1e-6


def quat_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw quaternions -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat(matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) xyzw quaternions with w >= 0."""
    m = np.asarray(matrix, dtype=np.float64)
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    q = np.where(q[:, 3:4] < 0, -q, q)
    return q.reshape(*m.shape[:-2], 4)


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    r = np.asarray(rotvec, dtype=np.float64)
    return Rotation.from_rotvec(r.reshape(-1, 3)).as_matrix().reshape(*r.shape[:-1], 3, 3)


def matrix_to_rotvec(matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) axis-angle vectors (the SO(3) logarithm)."""
    m = np.asarray(matrix, dtype=np.float64)
    return Rotation.from_matrix(m.reshape(-1, 3, 3)).as_rotvec().reshape(*m.shape[:-2], 3)


def rotation_angle(matrix: np.ndarray) -> np.ndarray:
    """Geodesic angle in radians of (..., 3, 3) rotations, arccos((tr R - 1) / 2).

    Evaluated as atan2(sin, cos) with sin from the skew part of R, which equals the arccos form
    but keeps full precision near 0 and pi, where arccos loses half the digits.
    """
    m = np.asarray(matrix, dtype=np.float64)
    cos = (np.trace(m, axis1=-2, axis2=-1) - 1.0) / 2.0
    skew = np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], axis=-1)
    sin = np.linalg.norm(skew, axis=-1) / 2.0
    return np.arctan2(sin, cos)


def continuous_quaternions(quats: np.ndarray) -> np.ndarray:
    """(T, 4) quaternions with each one's sign chosen to agree with the one before (q and -q are the same
    rotation; a per-frame w >= 0 convention makes a smooth turn through 180 degrees jump)."""
    quats = np.asarray(quats, dtype=np.float64)
    flips = np.sum(quats[1:] * quats[:-1], axis=-1) < 0.0
    signs = np.cumprod(np.r_[1.0, np.where(flips, -1.0, 1.0)])
    out: np.ndarray = quats * signs[:, None]
    return out


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation along the shortest arc, batched over leading axes.

    ``t = 0`` gives ``q0``, ``t = 1`` gives ``q1`` (or ``-q1``, the same rotation). As the angle
    between them goes to zero the weights tend to (1 - t, t), so no division by sin(0) happens.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = theta < SMALL_ANGLE
    safe_sin = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe_sin)
    w1 = np.where(small, t, np.sin(t * theta) / safe_sin)
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def torch_quat_to_matrix(q_xyzw):
    """(..., 4) xyzw quaternions (any norm) -> (..., 3, 3) rotation matrices, differentiable."""
    import torch

    q = q_xyzw / q_xyzw.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    x, y, z, w = q.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z),
        2 * (x * y - z * w),
        2 * (x * z + y * w),
        2 * (x * y + z * w),
        1 - 2 * (x * x + z * z),
        2 * (y * z - x * w),
        2 * (x * z - y * w),
        2 * (y * z + x * w),
        1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(*q.shape[:-1], 3, 3)


def torch_matrix_to_quat(matrix):
    """(..., 3, 3) rotation matrices -> (..., 4) xyzw quaternions with w >= 0, differentiable.

    Uses the largest of the four candidate denominators (Shepperd's method) so no branch divides
    by a value near zero.
    """
    import torch

    m = matrix
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    candidates = torch.stack(
        [1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22], dim=-1
    )
    best = candidates.argmax(dim=-1, keepdim=True)
    r = torch.sqrt(candidates.clamp_min(1e-12))
    x_from = torch.stack(
        [
            r[..., 0] / 2,
            (m[..., 0, 1] + m[..., 1, 0]) / (2 * r[..., 1]),
            (m[..., 0, 2] + m[..., 2, 0]) / (2 * r[..., 2]),
            (m[..., 2, 1] - m[..., 1, 2]) / (2 * r[..., 3]),
        ],
        -1,
    )
    y_from = torch.stack(
        [
            (m[..., 0, 1] + m[..., 1, 0]) / (2 * r[..., 0]),
            r[..., 1] / 2,
            (m[..., 1, 2] + m[..., 2, 1]) / (2 * r[..., 2]),
            (m[..., 0, 2] - m[..., 2, 0]) / (2 * r[..., 3]),
        ],
        -1,
    )
    z_from = torch.stack(
        [
            (m[..., 0, 2] + m[..., 2, 0]) / (2 * r[..., 0]),
            (m[..., 1, 2] + m[..., 2, 1]) / (2 * r[..., 1]),
            r[..., 2] / 2,
            (m[..., 1, 0] - m[..., 0, 1]) / (2 * r[..., 3]),
        ],
        -1,
    )
    w_from = torch.stack(
        [
            (m[..., 2, 1] - m[..., 1, 2]) / (2 * r[..., 0]),
            (m[..., 0, 2] - m[..., 2, 0]) / (2 * r[..., 1]),
            (m[..., 1, 0] - m[..., 0, 1]) / (2 * r[..., 2]),
            r[..., 3] / 2,
        ],
        -1,
    )
    q = torch.stack([c.gather(-1, best).squeeze(-1) for c in (x_from, y_from, z_from, w_from)], dim=-1)
    q = torch.where(q[..., 3:4] < 0, -q, q)
    return q / q.norm(dim=-1, keepdim=True)


def torch_slerp(q0, q1, t):
    """Differentiable shortest-arc SLERP of (..., 4) quaternions with weights t of shape (...)."""
    import torch

    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0 - 1e-7)
    theta = torch.acos(dot)
    t = t.unsqueeze(-1)
    sin_theta = torch.sin(theta)
    small = theta < 1e-3
    safe_sin = torch.where(small, torch.ones_like(sin_theta), sin_theta)
    w0 = torch.where(small, 1 - t, torch.sin((1 - t) * theta) / safe_sin)
    w1 = torch.where(small, t, torch.sin(t * theta) / safe_sin)
    out = w0 * q0 + w1 * q1
    return out / out.norm(dim=-1, keepdim=True)
