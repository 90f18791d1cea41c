"""Model backends on tiny randomly initialised models of the real architectures, saved and loaded
through the same upstream API a real checkpoint uses (no weights can be downloaded here)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import run_cli, write_config

pytestmark = [pytest.mark.slow]


def tiny_depth_anything(folder, depth_type: str = "metric"):
    import torch
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config, DPTImageProcessor

    torch.manual_seed(0)
    backbone = Dinov2Config(
        hidden_size=32,
        num_hidden_layers=4,
        num_attention_heads=2,
        intermediate_size=64,
        patch_size=14,
        image_size=56,
        out_features=["stage1", "stage2", "stage3", "stage4"],
        reshape_hidden_states=False,
    )
    config = DepthAnythingConfig(
        backbone_config=backbone,
        neck_hidden_sizes=[8, 16, 32, 32],
        reassemble_hidden_size=32,
        fusion_hidden_size=16,
        head_hidden_size=8,
        depth_estimation_type=depth_type,
        max_depth=2,
    )
    DepthAnythingForDepthEstimation(config).save_pretrained(folder)
    DPTImageProcessor(size={"height": 56, "width": 56}, keep_aspect_ratio=False, ensure_multiple_of=14).save_pretrained(
        folder
    )
    return folder


def test_monocular_depth_backend_runs_a_saved_depth_anything_model(synth_corpus, tmp_path):
    model = tiny_depth_anything(tmp_path / "depth-anything-tiny")
    stages = {
        "decode": {},
        "hands": {"backend": {"name": "synthetic"}},
        "mask": {"backend": {"name": "synthetic", "miss_probability": 0.0}},
        "pointmap": {"max_points": 800, "backend": {"name": "depth", "model": str(model), "batch_size": 3}},
    }
    config = write_config(tmp_path / "run.yaml", synth_corpus / "manifest.csv", stages)
    result = run_cli("run", str(config), "--no-progress", check=True)
    assert "Loading weights" not in result.stderr, "no progress bar of transformers' own in a run's log"
    tables = [pq.read_table(p) for p in sorted((tmp_path / "store" / "pointmap").rglob("points.parquet"))]
    assert len(tables) == 2
    for table in tables:
        assert len(table) == 16
        counts = table.column("num_points").to_numpy()
        confidence = table.column("confidence").to_numpy()
        assert (counts > 0).mean() > 0.7 and (counts <= 800).all(), "points wherever the object is masked"
        assert ((confidence > 0) == (counts > 0)).all() and (confidence <= 1).all()
        points = np.concatenate(
            [np.asarray(p, np.float32).reshape(-1, 3) for p in table.column("points_xyz_m").to_pylist()]
        )
        assert (points[:, 2] > 0).all() and (points[:, 2] <= 2.0 + 1e-5).all(), (
            "metric depth within the model's max_depth"
        )
        assert not table.column("cam_pose_valid").to_numpy(zero_copy_only=False).any()


def test_depth_backend_refuses_relative_models_and_missing_ones(synth_corpus, tmp_path):
    relative = tiny_depth_anything(tmp_path / "relative", depth_type="relative")
    for model, code in ((relative, "not_metric"), (tmp_path / "missing", "no_checkpoint")):
        stages = {
            "decode": {},
            "hands": {"backend": {"name": "synthetic"}},
            "mask": {"backend": {"name": "synthetic"}},
            "pointmap": {"backend": {"name": "depth", "model": str(model)}},
        }
        config = write_config(tmp_path / f"{code}.yaml", synth_corpus / "manifest.csv", stages, store=tmp_path / code)
        assert run_cli("run", str(config)).returncode == 1
        status = run_cli("status", str(config)).stdout
        assert code in status and "stages.pointmap.backend.model" in status
        assert ("no such file or directory" in status) == (code == "no_checkpoint"), status
