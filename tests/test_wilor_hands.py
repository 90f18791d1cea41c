"""The WiLoR hands adapter: its conversion of WiLoR-mini's output (arrays in that package's documented
format, made here from a known hand) into the video's camera, and its errors when the package or
the weights are missing. WiLoR-mini is not on PyPI and its weights are not public downloads, so the
model itself does not run here."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.optimize import least_squares

from pipeline.stage import StageError
from workers.backends.hands.wilor import WEIGHT_FILES, hand_from_wilor
from workers.backends.hands.wilor import Backend as WiLoRHands
from workers.backends.hands.wilor import Params as WiLoRHandsParams


def project(points: np.ndarray, focal: float, centre: np.ndarray) -> np.ndarray:
    return focal * points[:, :2] / points[:, 2:] + centre


def wilor_prediction(joints: np.ndarray, intrinsics, size: tuple[int, int]) -> dict:
    """What WiLoR-mini returns for a hand whose true camera joints are ``joints``: the metric shape in
    camera axes, a translation for its own camera (focal 5000 / 256 * max(W, H), centre of the image)
    that best explains the hand's true pixels, and the 2D keypoints that camera projects."""
    fx, fy, cx, cy = intrinsics
    pixels = joints[:, :2] / joints[:, 2:] * [fx, fy] + [cx, cy]
    focal, centre = 5000 / 256 * max(size), np.array(size, float) / 2
    shape = joints - joints[0] + [0.0, 0.0, 0.01]
    fit = least_squares(lambda t: (project(shape + t, focal, centre) - pixels).ravel(), x0=[0.0, 0.0, 10.0])
    return {
        "pred_keypoints_3d": shape[None],
        "pred_cam_t_full": fit.x[None],
        "scaled_focal_length": focal,
        "pred_keypoints_2d": project(shape + fit.x, focal, centre)[None],
    }


def test_wilor_output_is_placed_in_the_videos_camera(synth_corpus):
    import pandas as pd

    manifest = pd.read_csv(synth_corpus / "manifest.csv").iloc[0]
    intrinsics = (manifest.fx, manifest.fy, manifest.cx, manifest.cy)
    hands = pq.read_table(synth_corpus / "gt" / manifest.video_id / "hand_joints.parquet").to_pandas()
    row = hands[hands.valid].iloc[len(hands) // 2]
    joints = np.stack(row.joints_cam_m).astype(np.float64).reshape(21, 3)

    preds = wilor_prediction(joints, intrinsics, (128, 96))
    hand = hand_from_wilor(preds, 1.0, 0.8, intrinsics)
    assert hand is not None and hand.handedness == "right" and hand.score == pytest.approx(0.8)
    error = np.linalg.norm(hand.joints_cam - joints, axis=1)
    naive = np.linalg.norm(preds["pred_keypoints_3d"][0] + preds["pred_cam_t_full"][0] - joints, axis=1)
    assert error.mean() < 0.02, f"joints within {error.mean() * 100:.1f} cm of the truth on average"
    assert naive.mean() > 10 * error.mean(), "WiLoR's own translation is for its 5000-px camera, not the video's"
    assert np.allclose(hand.joints_px, preds["pred_keypoints_2d"][0])
    assert hand_from_wilor(preds, 0.0, 0.5, intrinsics).handedness == "left"


def test_wilor_names_the_missing_weights_then_the_missing_package(tmp_path):
    with pytest.raises(StageError) as missing:
        WiLoRHands(WiLoRHandsParams(pretrained_dir=str(tmp_path)))
    assert missing.value.code == "no_checkpoint"
    assert "stages.hands.backend.pretrained_dir" in missing.value.message and all(
        f in missing.value.message for f in WEIGHT_FILES
    )

    (tmp_path / "pretrained_models").mkdir()
    for name in WEIGHT_FILES:
        (tmp_path / "pretrained_models" / name).write_bytes(b"")
    with pytest.raises(StageError) as package:
        WiLoRHands(WiLoRHandsParams(pretrained_dir=str(tmp_path)))
    assert (
        package.value.code == "missing_package"
        and "pip install git+https://github.com/warmshao/WiLoR-mini" in package.value.message
    )
