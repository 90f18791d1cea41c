"""A kinematic right hand with the 21-joint MediaPipe / OpenPose topology.

Hand frame (metres): origin at the wrist, +x from the wrist towards the middle finger, +y towards
the thumb, +z out of the palm. Fingers flex about the hand's y axis towards +z; the thumb flexes
about its own axis towards the palm centre. ``closure`` in [0, 1] goes from an open hand to a
power grasp; ``spread`` fans the fingers. Bone lengths are those of an average adult hand.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from workers.geometry.hand import HAND_BONES, NUM_JOINTS

FINGERS = {
    # name: (first joint index, base position in the hand frame, bone lengths, splay angle in degrees)
    "index": (5, (0.090, 0.024, 0.0), (0.042, 0.025, 0.020), 6.0),
    "middle": (9, (0.095, 0.004, 0.0), (0.046, 0.029, 0.021), 0.0),
    "ring": (13, (0.088, -0.015, 0.0), (0.042, 0.027, 0.020), -6.0),
    "little": (17, (0.078, -0.032, 0.0), (0.033, 0.019, 0.018), -12.0),
}
THUMB_BASE = (0.024, 0.022, 0.008)
THUMB_BONES = (0.040, 0.033, 0.028)
MAX_FLEXION_DEG = (75.0, 95.0, 60.0)
BONES = HAND_BONES
"""The 20 bones drawn as capsules."""


def joints_in_hand_frame(closure: float, spread: float = 0.0) -> np.ndarray:
    """(21, 3) joint positions in the hand frame for a grasp ``closure`` in [0, 1]."""
    joints = np.zeros((NUM_JOINTS, 3))
    for first, base, lengths, splay in FINGERS.values():
        position = np.array(base)
        joints[first] = position
        yaw = Rotation.from_euler("z", splay * (1.0 + spread), degrees=True)
        pitch = 0.0
        for k, length in enumerate(lengths):
            pitch += np.radians(MAX_FLEXION_DEG[k] * closure)
            direction = yaw.apply([np.cos(pitch), 0.0, np.sin(pitch)])
            position = position + length * direction
            joints[first + k + 1] = position
    position = np.array(THUMB_BASE)
    joints[1] = position
    opposition = Rotation.from_euler("z", 40.0 + 25.0 * closure, degrees=True)
    bend = 0.0
    for k, length in enumerate(THUMB_BONES):
        bend += np.radians(25.0 + 35.0 * closure) if k else np.radians(10.0 + 20.0 * closure)
        direction = opposition.apply([np.cos(bend), 0.0, np.sin(bend)])
        position = position + length * direction
        joints[2 + k] = position
    return joints


def palm_centre_in_hand_frame(closure: float) -> np.ndarray:
    """Where a held object sits: in front of the palm, between the thumb and the fingers."""
    return np.array([0.065, 0.0, 0.045 + 0.01 * (1.0 - closure)])
