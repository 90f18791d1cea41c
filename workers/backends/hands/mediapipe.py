"""hands ``mediapipe``: MediaPipe Hands (palm detection + 21 hand landmarks) from the mediapipe
0.10.21 wheel, which ships both models, so it runs offline on CPU.

Per frame: the 21 image landmarks (MediaPipe / OpenPose order, scaled to decoded-frame pixels) and
MediaPipe's world landmarks, a metric hand shape in a hand-centred frame. The hand's position in the
camera comes from PnP of the world landmarks against the image landmarks with the video's
intrinsics, so the joints are camera-frame metres: ``joints_cam = R world + t``. Frames where no hand
is found are marked ``detected = False`` with NaN joints, never filled in.

MediaPipe labels handedness as if the image were mirrored (a selfie view); for ordinary camera
footage the label is swapped back here. With several hands in view, ``select`` keeps the most
confident one, or the left / right one.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from pipeline import progress
from pipeline.corpus import VideoItem
from workers.backends import BackendParams
from workers.geometry.camera import Intrinsics
from workers.tracks import Frames, HandDetection, HandTrack


class Params(BackendParams):
    name: Literal["mediapipe"] = "mediapipe"
    model_complexity: Literal[0, 1] = Field(1, description="0: the lite landmark model, 1: the full one")
    min_detection_confidence: float = Field(0.5, ge=0, le=1, description="MediaPipe's palm detection threshold")
    min_tracking_confidence: float = Field(
        0.5, ge=0, le=1, description="below this landmark confidence MediaPipe detects the hand again"
    )
    max_num_hands: int = Field(2, ge=1, description="hands MediaPipe looks for per frame (one is kept: select)")
    select: Literal["most_confident", "left", "right"] = Field(
        "most_confident", description="which hand is kept when several are in view"
    )
    mirrored: bool = Field(
        False, description="the footage is mirrored (selfie view): keep MediaPipe's handedness labels"
    )

    def identity(self) -> dict:
        from importlib.metadata import version

        return {"mediapipe": version("mediapipe")}


def camera_joints(world: np.ndarray, pixels: np.ndarray, intrinsics: Intrinsics) -> np.ndarray | None:
    """Camera-frame joints from metric hand-frame landmarks and their pixels (PnP); None if PnP fails."""
    import cv2

    fx, fy, cx, cy = intrinsics
    k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    ok, rvec, tvec = cv2.solvePnP(
        world.astype(np.float64), pixels.astype(np.float64), k, None, flags=cv2.SOLVEPNP_SQPNP
    )
    if not ok:
        return None
    ok, rvec, tvec = cv2.solvePnP(
        world.astype(np.float64),
        pixels.astype(np.float64),
        k,
        None,
        rvec,
        tvec,
        useExtrinsicGuess=True,
        flags=cv2.SOLVEPNP_ITERATIVE,
    )
    rotation, _ = cv2.Rodrigues(rvec)
    joints = world @ rotation.T + tvec.reshape(1, 3)
    return joints if ok and (joints[:, 2] > 0).all() else None


class Backend:
    def __init__(self, params: Params):
        self.params = params

    def tracker(self, static_images: bool):
        import mediapipe as mp

        p = self.params
        return mp.solutions.hands.Hands(
            static_image_mode=static_images,
            max_num_hands=p.max_num_hands,
            model_complexity=p.model_complexity,
            min_detection_confidence=p.min_detection_confidence,
            min_tracking_confidence=p.min_tracking_confidence,
        )

    def detect(self, tracker, rgb: np.ndarray, intrinsics: Intrinsics) -> HandDetection | None:
        """The selected hand in one RGB frame (H, W, 3) uint8, or None."""
        result = tracker.process(np.ascontiguousarray(rgb))
        if not result.multi_hand_landmarks:
            return None
        height, width = rgb.shape[:2]
        candidates = []
        for image_lm, world_lm, handed in zip(
            result.multi_hand_landmarks, result.multi_hand_world_landmarks, result.multi_handedness
        ):
            label = handed.classification[0].label.lower()
            if not self.params.mirrored:
                label = {"left": "right", "right": "left"}.get(label, label)
            pixels = np.array([[lm.x * width, lm.y * height] for lm in image_lm.landmark])
            world = np.array([[lm.x, lm.y, lm.z] for lm in world_lm.landmark])
            candidates.append((float(handed.classification[0].score), label, pixels, world))
        if self.params.select in ("left", "right"):
            candidates = [c for c in candidates if c[1] == self.params.select]
        if not candidates:
            return None
        score, label, pixels, world = max(candidates, key=lambda c: c[0])
        joints = camera_joints(world, pixels, intrinsics)
        if joints is None:
            return None
        return HandDetection(pixels, joints, label, score)

    def estimate(self, video: VideoItem, frames: Frames) -> HandTrack:
        with self.tracker(static_images=False) as tracker:
            return HandTrack.from_detections(
                [self.detect(tracker, rgb, frames.intrinsics) for rgb in progress.track(frames.images)]
            )
