"""Where the held object is, read off the hand: shared by the mask backends that pick the object at the hand.

The paper picks, among candidate object instances, the one nearest the hand. "Nearest" is measured
from the grasp centre: halfway between the knuckles and the fingertips, which lies on or beside a
held object whichever way the hand grips it.
"""

from __future__ import annotations

import numpy as np

from workers.tables import FINGERTIPS, KNUCKLES

TIPS, KNUCKLE_JOINTS = list(FINGERTIPS), list(KNUCKLES)


def grasp_centre(joints_px: np.ndarray) -> np.ndarray:
    """(2,) pixel point between the knuckles and the fingertips of (21, 2) image joints."""
    return 0.5 * (joints_px[TIPS].mean(axis=0) + joints_px[KNUCKLE_JOINTS].mean(axis=0))


def hand_scale(joints_px: np.ndarray) -> float:
    """Wrist-to-fingertips distance in pixels: the hand's size in the image."""
    return float(np.linalg.norm(joints_px[TIPS].mean(axis=0) - joints_px[0]))


def track_hands(images: list[np.ndarray], intrinsics: tuple[float, float, float, float]):
    """MediaPipe Hands over a video's RGB frames in tracking mode: per frame a HandDetection or None."""
    from workers.mediapipe_hands import MediaPipeHands, MediaPipeHandsParams

    hands = MediaPipeHands(MediaPipeHandsParams())
    with hands.tracker(static_images=False) as tracker:
        return [hands.detect(tracker, image, intrinsics) for image in images]
