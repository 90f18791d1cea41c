"""Synthetic hand joints: the ground-truth joints with hand-estimator-like errors.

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

import os
from typing import Literal

import numpy as np
import pyarrow.parquet as pq
from pydantic import Field

from pipeline.corpus import VideoItem
from pipeline.stage import StageParams
from pipeline.store import ArtifactDir
from workers.datasets.gt_corpus import project
from workers.synthetic.ground_truth import decoded_frames, gt_dir_for, video_rng
from workers.tables import NUM_JOINTS, column_array


class SyntheticHandsParams(StageParams):
    name: Literal["synthetic"] = "synthetic"
    gt_root: str | None = Field(None, description="ground-truth folder (default: gt/ beside the corpus's videos/)")
    seed: int = 0
    joint_noise_m: float = Field(0.004, ge=0)
    articulation_bias_m: float = Field(0.003, ge=0)
    root_noise_m: float = Field(0.01, ge=0)
    pixel_noise: float = Field(1.5, ge=0)
    drop_probability: float = Field(0.03, ge=0, le=1)


class SyntheticHands:
    def __init__(self, params: SyntheticHandsParams):
        self.params = params

    def run(self, video: VideoItem, decoded: ArtifactDir):
        p = self.params
        gt_dir = gt_dir_for(video, p.gt_root, "stages.hands.backend.gt_root")
        frames = decoded_frames(decoded)
        table = pq.read_table(os.path.join(gt_dir, "hand_joints.parquet"))
        by_frame = {int(f): i for i, f in enumerate(table.column("frame_index").to_pylist())}
        rows = np.array([by_frame[int(f)] for f in frames.source_frame_index])
        joints = column_array(table, "joints_cam_m", (NUM_JOINTS, 3))[rows]
        valid = table.column("valid").to_numpy(zero_copy_only=False)[rows]
        handedness = table.column("handedness").to_pylist()[0]
        rng = video_rng(p.seed, video.video_id, "hands")
        count = len(rows)
        bias = rng.normal(scale=p.articulation_bias_m, size=(1, NUM_JOINTS, 3))
        bias[:, 0] = 0.0
        root = rng.normal(scale=p.root_noise_m, size=(count, 1, 3)) * np.array([0.3, 0.3, 1.0])
        noisy = joints + bias + root + rng.normal(scale=p.joint_noise_m, size=joints.shape)
        pixel_scale = max(frames.width, frames.height) / 640.0
        pixels = project(noisy, frames.intrinsics) + rng.normal(scale=p.pixel_noise * pixel_scale, size=(count, NUM_JOINTS, 2))
        detected = valid & (rng.uniform(size=count) >= p.drop_probability)
        noisy[~detected] = np.nan
        pixels[~detected] = np.nan
        score = np.where(detected, 0.9, 0.0)
        return frames.frame_index, detected, pixels, noisy, [handedness] * count, score
