"""The MediaPipe hands backend on real photos and a real video (skipped when ../shared/data is absent)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from workers.backends.hands.mediapipe import Backend as MediaPipeHands
from workers.backends.hands.mediapipe import Params as MediaPipeHandsParams

from conftest import run_cli, write_config, write_manifest

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "realdata"
KEYPOINTS = REALDATA / "mmpose_hand_kpts"
needs_data = pytest.mark.skipif(not KEYPOINTS.is_dir(), reason=f"{REALDATA} is not present")


def annotated_images():
    for subset in ("onehand10k", "freihand"):
        annotations = json.loads((KEYPOINTS / subset / f"test_{subset}.json").read_text())
        images = {image["id"]: image for image in annotations["images"]}
        for item in annotations["annotations"]:
            yield subset, KEYPOINTS / subset / images[item["image_id"]]["file_name"], item


@needs_data
def test_hands_are_found_and_joints_land_on_the_annotated_keypoints():
    backend = MediaPipeHands(MediaPipeHandsParams())
    found, errors = 0, []
    items = list(annotated_images())
    for _, path, item in items:
        rgb = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
        height, width = rgb.shape[:2]
        with backend.tracker(static_images=True) as tracker:
            hand = backend.detect(tracker, rgb, (0.8 * width, 0.8 * width, width / 2, height / 2))
        if hand is None:
            continue
        found += 1
        truth = np.array(item["keypoints"], dtype=np.float64).reshape(21, 3)
        visible = truth[:, 2] > 0
        errors.append(
            np.linalg.norm(hand.joints_px[visible] - truth[visible, :2], axis=1).mean() / np.hypot(*item["bbox"][2:])
        )
        palm = np.linalg.norm(hand.joints_cam[9] - hand.joints_cam[0])
        assert (hand.joints_cam[:, 2] > 0).all() and 0.05 < palm < 0.14, (
            f"{path.name}: wrist to middle knuckle {palm:.3f} m"
        )
        assert hand.handedness in ("left", "right") and 0 < hand.score <= 1
    assert found >= 0.75 * len(items), f"a hand was found in {found} of {len(items)} photos"
    assert np.median(errors) < 0.1, f"median joint error {np.median(errors):.3f} of the hand box diagonal"


@needs_data
def test_unannotated_photos_of_hands_holding_objects_mostly_have_a_hand():
    backend = MediaPipeHands(MediaPipeHandsParams())
    photos = sorted(
        p for p in (REALDATA / "hand_photos_nogt").iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png")
    )
    found = 0
    for path in photos:
        rgb = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
        with backend.tracker(static_images=True) as tracker:
            found += (
                backend.detect(tracker, rgb, (rgb.shape[1], rgb.shape[1], rgb.shape[1] / 2, rgb.shape[0] / 2))
                is not None
            )
    assert photos and found >= 0.6 * len(photos), f"a hand was found in {found} of {len(photos)} photos"


@needs_data
def test_pipeline_hands_stage_with_mediapipe_on_a_real_video(tmp_path):
    import pyarrow.parquet as pq

    video = REALDATA / "hand_video_dexretarget" / "human_hand_video.mp4"
    manifest = write_manifest(tmp_path / "manifest.csv", [{"uri": str(video), "video_id": "dexretarget"}])
    config = write_config(
        tmp_path / "run.yaml",
        manifest,
        {"decode": {"max_frames": 24, "long_side": 640}, "hands": {"backend": {"name": "mediapipe"}}},
    )
    run_cli("run", str(config), check=True)
    table = pq.read_table(next((tmp_path / "store" / "hands").rglob("hands.parquet")))
    detected = table.column("detected").to_numpy(zero_copy_only=False)
    assert len(table) == 24 and detected.mean() > 0.8
    handedness = [h for h, d in zip(table.column("handedness").to_pylist(), detected) if d]
    assert max(set(handedness), key=handedness.count) == "right"
    joints = np.array([j for j, d in zip(table.column("joints_cam_m").to_pylist(), detected) if d])
    assert np.isfinite(joints).all() and (joints[..., 2] > 0).all()
    missing = np.array([j for j, d in zip(table.column("joints_px").to_pylist(), detected) if not d], dtype=float)
    assert missing.size == 0 or np.isnan(missing).all()
