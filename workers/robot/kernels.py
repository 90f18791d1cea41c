"""Small dense linear algebra for the robot checks' inner loops, compiled by numba.

The IK and the OSC law work on 3x3 to 7x7 matrices thousands of times a video, where numpy's and
LAPACK's per-call overhead is most of the cost and numba's BLAS / LAPACK bindings take seconds to
compile; these are plain loops. ``workers.robot.ik.warm`` and ``workers.robot.osc.warm`` compile them and
their callers once (``make setup``); numba keeps the machine code beside the modules.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a b`` for small 2-D arrays, in plain loops (numba's BLAS-backed ``@`` costs seconds to compile
    and more per call than it saves at these sizes)."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            for j in range(b.shape[1]):
                out[i, j] += a[i, k] * b[k, j]
    return out


@numba.njit(cache=True)
def spd_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^-1 b`` for a symmetric positive-definite ``a`` (n x n) and ``b`` (n x k), by Cholesky: the
    inertias here are 3x3 to 7x7, where LAPACK's call overhead is most of the cost (and numba's LAPACK
    bindings take seconds to compile)."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            total = a[i, j]
            for k in range(j):
                total -= low[i, k] * low[j, k]
            if i == j:
                low[i, i] = np.sqrt(max(total, 1e-300))
            else:
                low[i, j] = total / low[j, j]
    x = b.copy()
    for c in range(x.shape[1]):
        for i in range(n):  # forward: L y = b
            total = x[i, c]
            for k in range(i):
                total -= low[i, k] * x[k, c]
            x[i, c] = total / low[i, i]
        for i in range(n - 1, -1, -1):  # back: L^T x = y
            total = x[i, c]
            for k in range(i + 1, n):
                total -= low[k, i] * x[k, c]
            x[i, c] = total / low[i, i]
    return x


@numba.njit(cache=True)
def rotation_vector(m: np.ndarray) -> np.ndarray:
    """Axis-angle of a rotation matrix, closed form. Near a half turn, where the antisymmetric part
    vanishes, the axis comes from the symmetric part ``cos I + (1 - cos) a a^T``."""
    cos = min(1.0, max(-1.0, (m[0, 0] + m[1, 1] + m[2, 2] - 1.0) / 2.0))
    axis = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    angle = np.arccos(cos)
    if angle < 1e-6:
        return axis / 2.0
    if angle > np.pi - 1e-3:
        outer = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                outer[i, j] = (0.5 * (m[i, j] + m[j, i]) - (cos if i == j else 0.0)) / (1.0 - cos)
        k = int(np.argmax(np.array([outer[0, 0], outer[1, 1], outer[2, 2]])))
        unit = outer[:, k] / np.sqrt(max(outer[k, k], 1e-300))
        if (unit * axis).sum() < 0.0:
            unit = -unit
        return unit * angle
    return axis * (angle / (2.0 * np.sin(angle)))
