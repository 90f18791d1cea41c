"""hands ``wilor``: WiLoR, the paper's hand estimator, through the WiLoR-mini package.

WiLoR-mini is not on PyPI; the backend imports it when the user has installed it
(``pip install git+https://github.com/warmshao/WiLoR-mini``) and otherwise fails with that hint. Its
weights are read from ``pretrained_dir``, which must hold ``pretrained_models/`` with
``wilor_final.ckpt`` and ``detector.pt`` (WiLoR's ViT regressor and YOLO hand detector, CC-BY-NC-ND),
``MANO_RIGHT.pkl`` (from the MANO website, under its licence) and ``mano_mean_params.npz``; the
backend checks them first, so WiLoR-mini never falls back to downloading.

Per frame, WiLoR-mini's YOLO detector proposes hand boxes with a confidence and a side; the most
confident one (or the left / right one, ``select``) is lifted by ``predict_with_bboxes`` to 21
metric joints in OpenPose order. WiLoR explains the image with its own camera (focal
``5000 / 256 * max(W, H)``, principal point at the image centre), so its depth is not the video's:
the joints' image positions (``pred_keypoints_2d``) and metric shape (``pred_keypoints_3d``) are put
in the video's camera by PnP with the video's intrinsics, as for MediaPipe. Frames without a hand
are marked, not invented.
"""

from __future__ import annotations

import os
from typing import Literal

import numpy as np
from pydantic import Field

from pipeline.corpus import VideoItem
from pipeline.stage import StageError
from workers.backends import BackendParams
from workers.backends.hands.mediapipe import camera_joints
from workers.devices import DeviceParams
from workers.geometry.camera import Intrinsics
from workers.geometry.hand import NUM_JOINTS
from workers.pretrained import weights_identity
from workers.tracks import Frames, HandDetection, HandTrack

WEIGHTS_KEY = "stages.hands.backend.pretrained_dir"
WEIGHT_FILES = ("wilor_final.ckpt", "detector.pt", "MANO_RIGHT.pkl", "mano_mean_params.npz")
INSTALL_HINT = "pip install git+https://github.com/warmshao/WiLoR-mini"


class Params(DeviceParams, BackendParams):
    name: Literal["wilor"] = "wilor"
    pretrained_dir: str = Field(description="folder whose pretrained_models/ holds " + ", ".join(WEIGHT_FILES))
    hand_conf: float = Field(0.3, ge=0, le=1, description="the hand detector's confidence threshold")
    select: Literal["most_confident", "left", "right"] = Field(
        "most_confident", description="which hand is kept when several are in view"
    )

    def identity(self) -> dict:
        folder = os.path.join(os.path.expanduser(self.pretrained_dir), "pretrained_models")
        return {"weights": {name: weights_identity(os.path.join(folder, name)) for name in WEIGHT_FILES}}


def hand_from_wilor(preds: dict, is_right: float, score: float, intrinsics: Intrinsics) -> HandDetection | None:
    """One WiLoR-mini prediction (its ``wilor_preds`` dict) as a hand in the video's camera, or None if PnP fails."""
    shape = np.asarray(preds["pred_keypoints_3d"], np.float64).reshape(NUM_JOINTS, 3)
    pixels = np.asarray(preds["pred_keypoints_2d"], np.float64).reshape(NUM_JOINTS, 2)
    joints = camera_joints(shape, pixels, intrinsics)
    if joints is None:
        return None
    return HandDetection(pixels, joints, "right" if is_right >= 0.5 else "left", float(score))


class Backend:
    def __init__(self, params: Params):
        from workers.devices import torch_device

        self.params = params
        folder = os.path.join(os.path.expanduser(params.pretrained_dir), "pretrained_models")
        if missing := [f for f in WEIGHT_FILES if not os.path.isfile(os.path.join(folder, f))]:
            raise StageError(
                "no_checkpoint",
                f"{WEIGHTS_KEY}: {folder} lacks {', '.join(missing)}; put WiLoR's "
                "wilor_final.ckpt and detector.pt, MANO_RIGHT.pkl (MANO website) and "
                "mano_mean_params.npz there",
            )
        try:
            from wilor_mini.pipelines.wilor_hand_pose3d_estimation_pipeline import WiLorHandPose3dEstimationPipeline
        except ImportError as exc:
            raise StageError(
                "missing_package",
                f"stages.hands.backend 'wilor' needs WiLoR-mini, which is not installed ({exc}): {INSTALL_HINT}",
            ) from exc
        import torch

        self.pipe = WiLorHandPose3dEstimationPipeline(
            device=torch.device(torch_device(params.device)),
            dtype=torch.float32,
            wilor_pretrained_dir=os.path.expanduser(params.pretrained_dir),
            verbose=False,
        )

    def detect(self, rgb: np.ndarray, intrinsics: Intrinsics) -> HandDetection | None:
        boxes = self.pipe.hand_detector(rgb, conf=self.params.hand_conf, verbose=False)[0].boxes.data.cpu().numpy()
        if self.params.select != "most_confident":
            boxes = boxes[(boxes[:, 5] >= 0.5) == (self.params.select == "right")]
        if not len(boxes):
            return None
        best = boxes[int(np.argmax(boxes[:, 4]))]
        prediction = self.pipe.predict_with_bboxes(rgb, best[None, :4], [float(best[5])])[0]
        return hand_from_wilor(prediction["wilor_preds"], float(best[5]), float(best[4]), intrinsics)

    def estimate(self, video: VideoItem, frames: Frames) -> HandTrack:
        return HandTrack.from_detections([self.detect(rgb, frames.intrinsics) for rgb in frames.images])
