"""Periodic re-anchoring of a chained rotation trajectory (the paper's drift correction).

Chained relative rotations drift. Every K frames a direct estimate D of the rotation from the
segment's first frame s to its last frame e replaces the chained one, and the correction
Q = D (R_e R_s^T)^T is spread over the segment by SLERP from the identity, so frame s + k gets
the fraction k / (e - s) of it and the trajectory has no jumps:

    R'_(s+k) = slerp(I, Q, k / (e - s)) (R_(s+k) R_s^T) R'_s

Rotations act in the camera frame (``R_j = R_ij R_i``), as everywhere in this project.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def segments(length: int, every: int) -> list[tuple[int, int]]:
    """(start, end) frame pairs every ``every`` frames; the last one ends at the last frame."""
    if every <= 0 or length < 2:
        return []
    return [(s, min(s + every, length - 1)) for s in range(0, length - 1, every)]


def reanchor(rotations: np.ndarray, anchors: list[tuple[int, int, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Corrected (T, 3, 3) rotations, and each anchor's correction angle (radians).

    ``anchors`` are (start, end, D) with D the direct rotation from frame start to frame end,
    in time order and not overlapping (they may share end and start frames).
    """
    r = np.asarray(rotations, dtype=np.float64)
    out = r.copy()
    angles = []
    done = 0
    for start, end, direct in anchors:
        if start < done or end <= start:
            raise ValueError(f"anchors must be ordered and non-overlapping; got ({start}, {end}) after frame {done}")
        for k in range(done + 1, start + 1):
            out[k] = r[k] @ r[done].T @ out[done]
        chained = r[end] @ r[start].T
        correction = Rotation.from_matrix(direct @ chained.T).as_rotvec()
        angles.append(float(np.linalg.norm(correction)))
        for k in range(start + 1, end + 1):
            fraction = (k - start) / (end - start)
            out[k] = Rotation.from_rotvec(fraction * correction).as_matrix() @ r[k] @ r[start].T @ out[start]
        done = end
    for k in range(done + 1, len(r)):
        out[k] = r[k] @ r[done].T @ out[done]
    return out, np.array(angles)
