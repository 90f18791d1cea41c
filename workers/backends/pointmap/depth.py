"""pointmap ``depth``: monocular metric depth through transformers, back-projected with the intrinsics.

Any depth-estimation checkpoint that ``AutoModelForDepthEstimation`` loads and that predicts metres:
Depth Anything V2 metric (``depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf`` and the
other sizes) or Depth Pro (``apple/DepthPro-hf``), named by a local directory or a hub id. Relative
(affine-invariant) checkpoints are refused, since their output is not a depth. Depth Pro also
estimates the focal length; with ``use_predicted_focal`` it replaces the default intrinsics of
videos whose manifest gave none. Frames go through the model in batches, depth is resized to the
frame and the pixels under the mask stage's mask are back-projected (the support plane is fitted to the
rest, ``workers.geometry.support_plane``); there is no camera motion
(poses marked invalid) and the confidence is the fraction of mask pixels with a valid depth.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from pipeline import progress
from pipeline.corpus import VideoItem
from pipeline.stage import StageError
from workers.geometry.camera import backproject
from workers.geometry.support_plane import support_plane
from workers.pretrained import PretrainedParams, load_backend_model
from workers.seeding import video_rng
from workers.tracks import Frames, HandTrack, MaskTrack, PointTrack

MODEL_KEY = "stages.pointmap.backend.model"


class Params(PretrainedParams):
    name: Literal["depth"] = "depth"
    model: str = Field(
        "depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf",
        description="metric depth checkpoint: a local directory or a hub id",
    )
    batch_size: int = Field(4, ge=1, description="frames per depth network call")
    use_predicted_focal: bool = Field(
        True, description="Depth Pro: use its focal length when the manifest had no intrinsics"
    )


class Backend:
    def __init__(self, params: Params):
        self.params = params
        self.device, self.model, self.processor = load_backend_model(
            params, "AutoModelForDepthEstimation", "AutoImageProcessor", "depth model", MODEL_KEY
        )
        kind = getattr(self.model.config, "depth_estimation_type", "metric")
        if kind != "metric":
            raise StageError(
                "not_metric",
                f"{params.model!r} predicts {kind} depth, not metres; set {MODEL_KEY} to a metric "
                "checkpoint (Depth Anything V2 Metric, Depth Pro)",
            )

    def predict(self, images: list[np.ndarray]) -> tuple[list[np.ndarray], list[float | None]]:
        """Per image, depth in metres at the image size, and the predicted focal length in pixels (or None)."""
        import torch

        inputs = self.processor(images=images, return_tensors="pt").to(self.device)
        with torch.no_grad():
            outputs = self.model(**inputs)
        post = self.processor.post_process_depth_estimation(outputs, target_sizes=[img.shape[:2] for img in images])
        depths = [p["predicted_depth"].float().cpu().numpy() for p in post]
        focals = [float(p["focal_length"]) if p.get("focal_length") is not None else None for p in post]
        return depths, focals

    def reconstruct(self, video: VideoItem, frames: Frames, masks: MaskTrack, hands: HandTrack) -> PointTrack:
        images = frames.images
        depths, focals = [], []
        for begin in range(0, len(images), self.params.batch_size):
            d, f = self.predict(images[begin : begin + self.params.batch_size])
            depths += d
            focals += f
            progress.advance(len(depths), len(images))
        intrinsics = frames.intrinsics
        known = [f for f in focals if f]
        if self.params.use_predicted_focal and known and frames.intrinsics_source != "manifest":
            focal = float(np.median(known))
            intrinsics = (focal, focal, intrinsics[2], intrinsics[3])
        rng = video_rng(0, video.video_id, "support-plane")
        points, confidence, planes = [], [], []
        for depth, mask in zip(depths, masks.masks):
            planes.append(support_plane(depth, intrinsics, mask, rng))
            if mask is None:
                points.append(np.zeros((0, 3)))
                confidence.append(0.0)
                continue
            valid = np.isfinite(depth) & (depth > 0)
            points.append(backproject(np.where(valid, depth, 0.0), mask, intrinsics))
            confidence.append(float((valid & mask).sum() / max(1, mask.sum())))
        return PointTrack.from_clouds(points, confidence, support_plane=planes)
