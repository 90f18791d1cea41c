"""Temporal smoothing without phase lag: centred windows that shrink at the borders.

Rotations: sliding-window quaternion averaging by the eigenvector method (Markley et al. 2007:
the average is the principal eigenvector of sum_i w_i q_i q_i^T, which is blind to the q / -q sign).
Translations: a centred moving average.
"""

from __future__ import annotations

import numpy as np


def average_quaternions(q_xyzw: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Average of (N, 4) quaternions (either sign each) as a unit xyzw quaternion with w >= 0."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    w = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=np.float64)
    accumulator = np.einsum("n,ni,nj->ij", w, q, q)
    _, vectors = np.linalg.eigh(accumulator)
    mean = vectors[:, -1]
    return mean if mean[3] >= 0 else -mean


def _windows(length: int, window: int):
    half = max(0, window // 2)
    for i in range(length):
        reach = min(half, i, length - 1 - i)
        yield i, i - reach, i + reach + 1


def smooth_quaternions(q_xyzw: np.ndarray, window: int) -> np.ndarray:
    """Centred sliding-window average of a (T, 4) quaternion sequence; window 1 returns the input.

    Near the ends the window shrinks symmetrically so the output is never shifted in time.
    """
    q = np.asarray(q_xyzw, dtype=np.float64)
    if window <= 1:
        return q.copy()
    out = np.empty_like(q)
    for i, lo, hi in _windows(len(q), window):
        mean = average_quaternions(q[lo:hi])
        out[i] = mean if np.dot(mean, q[i]) >= 0 else -mean
    return out


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of (T, D) values with symmetric shrinking windows at the ends."""
    x = np.asarray(values, dtype=np.float64)
    if window <= 1:
        return x.copy()
    cumulative = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    out = np.empty_like(x)
    for i, lo, hi in _windows(len(x), window):
        out[i] = (cumulative[hi] - cumulative[lo]) / (hi - lo)
    return out
