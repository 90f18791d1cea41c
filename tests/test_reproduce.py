"""docs/reproduce.md end to end on a DexYCB fixture in the official layout: import the S3 splits, run
perception, train the ``paper`` network two epochs, run the test split with that checkpoint, evaluate.

The shipped configs (``configs/paper/``) are used as they are, with only what this machine cannot have
replaced: the paths (a temporary directory), the perception backends (the dataset's own annotations, the
chain docs/reproduce.md names for a machine without the weights), DINOv2 (a tiny randomly initialised one
saved with ``save_pretrained``) and the recipe's size (two epochs on a handful of windows, 112-pixel crops).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from workers.datasets import dexycb

from conftest import run_cli
from helpers.models import save_tiny_dinov2

pytestmark = [pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
W, H, FRAMES = 96, 72, 10
FX, FY, CX, CY = 90.0, 90.0, 47.5, 35.5
GRASPED = 14
ORACLE_PERCEPTION = {
    "mask": {"backend": {"name": "provided"}},
    "pointmap": {"backend": {"name": "rgbd"}},
    "hands": {"backend": {"name": "provided"}},
}
SEQUENCES = {"train": 0, "val": 15, "test": 35}  # positions in object groups 0, 3 (val) and 7 (test) of S3


def object_pose(i: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    turn = Rotation.from_euler("xyz", [6 * i, 4 * i + seed, -3 * i], degrees=True).as_matrix()
    return turn, np.array([0.005 * i - 0.02, 0.003 * i, 0.5])


def write_frames(camera: Path, seed: int) -> None:
    """A box held by a hand that moves with it: colour, aligned depth, labels (seg, object poses, joints)."""
    rng = np.random.default_rng(seed)
    box = rng.uniform(-1, 1, (400, 3)) * [0.03, 0.02, 0.015]
    face = rng.integers(0, 3, 400)
    box[np.arange(400), face] = np.sign(box[np.arange(400), face]) * np.array([0.03, 0.02, 0.015])[face]
    grip = rng.normal(scale=0.025, size=(21, 3)) + [0.0, 0.04, 0.0]
    camera.mkdir(parents=True)
    for i in range(FRAMES):
        r, t = object_pose(i, seed)
        points = box @ r.T + t
        u = np.round(points[:, 0] / points[:, 2] * FX + CX).astype(int)
        v = np.round(points[:, 1] / points[:, 2] * FY + CY).astype(int)
        seg = np.zeros((H, W), np.uint8)
        depth = np.zeros((H, W), np.uint16)
        for x, y, z in zip(u, v, points[:, 2]):
            seg[y - 1 : y + 2, x - 1 : x + 2] = GRASPED
            depth[y - 1 : y + 2, x - 1 : x + 2] = int(z * 1000)
        image = np.full((H, W, 3), 90, np.uint8)
        image[seg == GRASPED] = (40, 160, 220)
        cv2.imwrite(str(camera / f"color_{i:06d}.jpg"), image)
        cv2.imwrite(str(camera / f"aligned_depth_to_color_{i:06d}.png"), depth)
        pose_y = np.zeros((2, 3, 4))
        pose_y[1] = np.hstack([r, t[:, None]])
        joints = grip @ r.T + t
        np.savez(
            camera / f"labels_{i:06d}.npz",
            seg=seg,
            pose_y=pose_y,
            joint_3d=joints[None],
            joint_2d=np.stack([joints[:, 0] / joints[:, 2] * FX + CX, joints[:, 1] / joints[:, 2] * FY + CY], -1)[None],
            pose_m=np.zeros((1, 51)),
        )


def make_dexycb(root: Path) -> None:
    """Every subject's 100 sequences (the splits are defined by position); frames for two cameras in one
    sequence of each of S3's train, val and test object groups."""
    intrinsics = root / "calibration" / "intrinsics"
    intrinsics.mkdir(parents=True)
    for serial in dexycb.SERIALS:
        (intrinsics / f"{serial}_640x480.yml").write_text(
            yaml.safe_dump({"color": {"fx": FX, "fy": FY, "ppx": CX, "ppy": CY}})
        )
    meta = {"ycb_ids": [4, GRASPED], "ycb_grasp_ind": 1, "mano_sides": ["right"], "num_frames": FRAMES}
    for subject in dexycb.SUBJECTS:
        for position in range(100):
            sequence = root / subject / f"seq_{position:03d}"
            sequence.mkdir(parents=True)
            (sequence / "meta.yml").write_text(yaml.safe_dump(meta))
    for seed, position in enumerate(SEQUENCES.values()):
        for k, serial in enumerate(dexycb.SERIALS[:2]):
            write_frames(root / dexycb.SUBJECTS[0] / f"seq_{position:03d}" / serial, 10 * seed + k)


def shipped(name: str) -> dict:
    return yaml.safe_load((ROOT / "configs" / "paper" / name).read_text())


def run_config(tmp_path: Path, subset: str, **compose) -> Path:
    """configs/paper/dexycb_s3_<subset>.yaml with the fixture's paths and the oracle perception."""
    config = shipped(f"dexycb_s3_{subset}.yaml")
    config["store"] = str(tmp_path / "runs" / f"dexycb_s3_{subset}")
    config["corpus"] = str(tmp_path / "data" / f"dexycb_s3_{subset}" / "manifest.csv")
    config["stages"].update(ORACLE_PERCEPTION)
    if "compose" in config["stages"]:
        config["stages"]["compose"].update(compose)
    path = tmp_path / f"dexycb_s3_{subset}.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def test_the_reproduction_recipe_runs_from_an_official_layout_to_the_eval_table(tmp_path):
    make_dexycb(tmp_path / "dexycb")
    for subset in SEQUENCES:
        out = tmp_path / "data" / f"dexycb_s3_{subset}"
        run_cli(
            "import",
            "dexycb",
            "--src",
            str(tmp_path / "dexycb"),
            "--split",
            "s3",
            "--subset",
            subset,
            "--out",
            str(out),
            check=True,
        )
        videos = (out / "manifest.csv").read_text().splitlines()[1:]
        assert len(videos) == 2 and all(f"seq_{SEQUENCES[subset]:03d}" in v for v in videos), (subset, videos)

    runs = [run_config(tmp_path, "train"), run_config(tmp_path, "val")]
    for config in runs:
        run_cli("run", str(config), "--no-progress", check=True)

    save_tiny_dinov2(tmp_path / "dinov2-tiny")
    recipe = shipped("train_paper.yaml")
    assert recipe["model"]["preset"] == "paper" and recipe["optim"]["batch_size"] == 128
    recipe.update(run=[str(c) for c in runs], out=str(tmp_path / "runs" / "train"), threads=1, device="cpu")
    recipe["model"]["overrides"].update(
        backbone_id=str(tmp_path / "dinov2-tiny"), crop_size=112, attention_pairs=1, joint_blocks=1
    )
    recipe["data"].update(val_videos=1, windows_per_video=4)
    recipe["optim"].update(epochs=2, batch_size=4)
    (tmp_path / "train.yaml").write_text(yaml.safe_dump(recipe, sort_keys=False))
    run_cli("train", str(tmp_path / "train.yaml"), "--no-progress", check=True)
    metrics = (tmp_path / "runs" / "train" / "metrics.csv").read_text().splitlines()
    assert len(metrics) == 3, metrics  # a header and the two epochs
    checkpoint = tmp_path / "runs" / "train" / "model"
    assert (checkpoint / "model.safetensors").is_file()
    cached = sorted((tmp_path / "runs" / "train" / "features").glob("*.npy"))
    assert len(cached) == 4, "each video's frames encoded once by DINOv2, kept for the next training run"

    # another head recipe on the same frames reads those features instead of running DINOv2 again
    recipe.update(out=str(tmp_path / "runs" / "train_again"))
    recipe["data"].update(feature_cache=str(tmp_path / "runs" / "train" / "features"))
    recipe["optim"].update(epochs=1, lr=3e-4)
    (tmp_path / "train_again.yaml").write_text(yaml.safe_dump(recipe, sort_keys=False))
    again = run_cli("train", str(tmp_path / "train_again.yaml"), "--no-progress", check=True)
    assert "backbone features: 0 videos computed, 4 read" in again.stderr, again.stderr

    test = run_config(tmp_path, "test", checkpoint=str(checkpoint), device="cpu")
    tested = run_cli("run", str(test), "--no-progress", check=True)
    assert "Loading weights" not in tested.stderr, "DINOv2 loads without a progress bar of transformers' own"
    info = json.loads(next((tmp_path / "runs" / "dexycb_s3_test" / "compose").rglob("compose.json")).read_text())
    assert Path(info["checkpoint"]) == checkpoint, "the test split ran the checkpoint just trained"
    report = tmp_path / "eval.json"
    result = run_cli(
        "eval", "--pred", str(test), "--gt", str(tmp_path / "data" / "dexycb_s3_test"), "--out", str(report), check=True
    )
    assert "full pipeline" in result.stdout
    rows = next(iter(json.loads(report.read_text())["datasets"].values()))
    for variant in ("object_only", "hand_only", "learned_alpha", "full"):
        assert rows[variant]["videos"] == 2 and np.isfinite(rows[variant]["are_deg"]), (variant, rows[variant])
