"""The 21-joint hand (MediaPipe / OpenPose order) and where a held object is, read off its image joints.

Joints: 0 wrist; 1-4 thumb; 5-8 index; 9-12 middle; 13-16 ring; 17-20 little; each finger base to tip.
The paper picks, among candidate object instances, the one nearest the hand; "nearest" is measured
from the grasp centre, halfway between the knuckles and the fingertips, which lies on or beside a
held object whichever way the hand grips it.
"""

from __future__ import annotations

import numpy as np

NUM_JOINTS = 21
HAND_BONES = (
    [(0, 1), (1, 2), (2, 3), (3, 4)]
    + [(0, 5), (0, 9), (0, 13), (0, 17)]
    + [(b + i, b + i + 1) for b in (5, 9, 13, 17) for i in range(3)]
)
"""The 20 bones of the 21-joint hand: thumb chain, wrist to each knuckle, the finger phalanges."""
KNUCKLE_LINE = [(5, 9), (9, 13), (13, 17)]
"""Links across the knuckles, which close the palm in drawings."""
FINGERTIPS = (4, 8, 12, 16, 20)
KNUCKLES = (5, 9, 13, 17)


def grasp_centre(joints_px: np.ndarray) -> np.ndarray:
    """(2,) pixel point between the knuckles and the fingertips of (21, 2) image joints."""
    return 0.5 * (joints_px[list(FINGERTIPS)].mean(axis=0) + joints_px[list(KNUCKLES)].mean(axis=0))


def hand_scale(joints_px: np.ndarray) -> float:
    """Wrist-to-fingertips distance in pixels: the hand's size in the image."""
    return float(np.linalg.norm(joints_px[list(FINGERTIPS)].mean(axis=0) - joints_px[0]))
