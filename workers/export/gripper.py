"""A gripper command from the video: closed while the hand holds the object.

Observable and scale-free: the hand counts as holding when at least ``min_fingertips`` of its five
fingertips (joints 4, 8, 12, 16, 20) lie on the object's mask grown by ``reach_px`` pixels. A single
frame's flip is removed by a 3-frame majority vote.
"""

from __future__ import annotations

import numpy as np

from workers.geometry.hand import FINGERTIPS

CLOSED, OPEN = 1.0, -1.0


def holding(
    masks: list[np.ndarray | None],
    joints_px: np.ndarray,
    detected: np.ndarray,
    reach_px: int = 6,
    min_fingertips: int = 2,
) -> np.ndarray:
    import cv2

    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * reach_px + 1, 2 * reach_px + 1))
    held = np.zeros(len(masks), bool)
    for t, mask in enumerate(masks):
        if mask is None or not detected[t]:
            continue
        grown = cv2.dilate(mask.astype(np.uint8), kernel) > 0
        tips = np.round(joints_px[t, list(FINGERTIPS)]).astype(int)
        inside = (tips[:, 0] >= 0) & (tips[:, 0] < grown.shape[1]) & (tips[:, 1] >= 0) & (tips[:, 1] < grown.shape[0])
        held[t] = int(grown[tips[inside, 1], tips[inside, 0]].sum()) >= min_fingertips
    if len(held) >= 3:
        padded = np.r_[held[0], held, held[-1]].astype(int)
        held = (padded[:-2] + padded[1:-1] + padded[2:]) >= 2
    return held


def gripper_command(held: np.ndarray) -> np.ndarray:
    return np.where(held, CLOSED, OPEN)
