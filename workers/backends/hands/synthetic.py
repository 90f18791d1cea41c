"""hands ``synthetic``: the ground-truth joints (``provided``) with hand-estimator-like errors.

Defaults, and what they stand for:
- ``joint_noise_m = 0.004``: 4 mm of independent jitter per joint, the order of the PA-MPJPE
  (about 5 mm) that single-image estimators such as WiLoR report on FreiHAND;
- ``articulation_bias_m = 0.003``: a per-video, per-joint constant offset (the estimator's
  systematic error on one person's hand), so the hand shape is consistently a little wrong;
- ``root_noise_m = 0.01``: per-frame error of the whole hand's position, mostly along depth,
  because monocular root depth is the least certain quantity;
- ``pixel_noise = 1.5``: 2D keypoint jitter in pixels at a 640-px long side;
- ``drop_probability = 0.03``: frames where no hand is detected (motion blur, heavy occlusion).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from pipeline.corpus import VideoItem
from workers.backends.hands import provided
from workers.geometry.camera import project
from workers.geometry.hand import NUM_JOINTS
from workers.seeding import video_rng
from workers.tracks import Frames, HandTrack


class Params(provided.Params):
    name: Literal["synthetic"] = "synthetic"  # type: ignore[assignment]
    seed: int = Field(0, description="seed of the simulated errors (with the video id)")
    joint_noise_m: float = Field(0.004, ge=0, description="per-frame jitter of each joint, metres")
    articulation_bias_m: float = Field(0.003, ge=0, description="per-video constant offset of each joint, metres")
    root_noise_m: float = Field(0.01, ge=0, description="per-frame error of the whole hand's position, metres")
    pixel_noise: float = Field(1.5, ge=0, description="2D keypoint jitter, pixels at a 640-px long side")
    drop_probability: float = Field(0.03, ge=0, le=1, description="share of frames with no hand detected")


class Backend(provided.Backend):
    score = 0.9
    params: Params

    def estimate(self, video: VideoItem, frames: Frames) -> HandTrack:
        p = self.params
        exact = super().estimate(video, frames)
        rng = video_rng(p.seed, video.video_id, "hands")
        count = len(exact)
        bias = rng.normal(scale=p.articulation_bias_m, size=(1, NUM_JOINTS, 3))
        bias[:, 0] = 0.0
        root = rng.normal(scale=p.root_noise_m, size=(count, 1, 3)) * np.array([0.3, 0.3, 1.0])
        noisy = exact.joints_cam + bias + root + rng.normal(scale=p.joint_noise_m, size=exact.joints_cam.shape)
        pixel_scale = max(frames.width, frames.height) / 640.0
        pixels = project(noisy, frames.intrinsics) + rng.normal(
            scale=p.pixel_noise * pixel_scale, size=(count, NUM_JOINTS, 2)
        )
        detected = exact.detected & (rng.uniform(size=count) >= p.drop_probability)
        noisy[~detected] = np.nan
        pixels[~detected] = np.nan
        return HandTrack(
            detected=detected,
            joints_px=pixels,
            joints_cam=noisy,
            handedness=exact.handedness,
            score=np.where(detected, self.score, 0.0),
        )
