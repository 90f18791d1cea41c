"""Umeyama alignment: the similarity transform that best maps one point set onto another."""

from __future__ import annotations

import numpy as np


def umeyama(
    source: np.ndarray, target: np.ndarray, with_scale: bool = True, weights: np.ndarray | None = None
) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) minimising sum w_i ||target_i - (s R source_i + t)||^2 for (N, 3) point sets (Umeyama 1991;
    ``weights`` (N,) non-negative, None: uniform).

    Needs at least two distinct points for a scale and three non-collinear ones for a unique rotation;
    degenerate input still returns a valid rotation (reflections are fixed with the sign of det).
    """
    x = np.asarray(source, dtype=np.float64)
    y = np.asarray(target, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2:
        raise ValueError(f"umeyama needs two (N, D) arrays of the same shape, got {x.shape} and {y.shape}")
    w = np.full(len(x), 1.0 / len(x)) if weights is None else np.asarray(weights, np.float64) / np.sum(weights)
    mean_x, mean_y = w @ x, w @ y
    xc, yc = x - mean_x, y - mean_y
    covariance = (yc * w[:, None]).T @ xc
    u, d, vt = np.linalg.svd(covariance)
    s_fix = np.eye(x.shape[1])
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s_fix[-1, -1] = -1.0
    rotation = u @ s_fix @ vt
    variance_x = float(w @ (xc**2).sum(axis=1))
    scale = float(np.trace(np.diag(d) @ s_fix) / variance_x) if with_scale and variance_x > 0 else 1.0
    translation = mean_y - scale * rotation @ mean_x
    return scale, rotation, translation
