"""The embedded defaults, which need no downloaded weights: the classical mask (or, with captured depth,
the rgbd mask) and MediaPipe hands (with the capture's depth for the point map) on a synthetic clip,
through ComPose and anchoring."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from workers.formats import (
    ANCHOR_TRAJECTORY_SCHEMA,
    HANDS_SCHEMA,
    MASKS_SCHEMA,
    POINTS_SCHEMA,
    decode_labels,
    decode_mask,
)

from conftest import run_cli, write_config

pytestmark = [pytest.mark.slow]


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    from workers.synth import SynthSpec, write_corpus

    out = tmp_path_factory.mktemp("defaults_clip")
    write_corpus(str(out), SynthSpec(videos=1, seed=0, frames=48, width=320, height=240))
    return out


def _mean_iou(masks: pq.Table, clip) -> float:
    truth = pq.read_table(next((clip / "gt").iterdir()) / "masks.parquet").column("mask_png").to_pylist()
    ious = []
    for png, gt_png in zip(masks.column("mask_png").to_pylist(), truth):
        mask, object_pixels = decode_mask(png), decode_labels(gt_png) == 1
        ious.append(0.0 if mask is None else (mask & object_pixels).sum() / max(1, (mask | object_pixels).sum()))
    return float(np.mean(ious))


@pytest.mark.parametrize("mask_backend, least_iou", [("classical", 0.6), ("rgbd", 0.6)])
def test_embedded_defaults_run_end_to_end_and_the_mask_overlaps_the_object(clip, tmp_path, mask_backend, least_iou):
    stages = {
        "decode": {},
        "mask": {"backend": {"name": mask_backend}},
        "pointmap": {"backend": {"name": "rgbd"}},
        "hands": {},
        "compose": {},
        "anchor": {},
    }
    config = write_config(tmp_path / "run.yaml", clip / "manifest.csv", stages)
    run_cli("run", str(config), check=True)
    store = tmp_path / "store"
    tables = {
        name: pq.read_table(next((store / stage).rglob(name)))
        for stage, name in (
            ("mask", "masks.parquet"),
            ("pointmap", "points.parquet"),
            ("hands", "hands.parquet"),
            ("anchor", "trajectory.parquet"),
        )
    }
    assert tables["masks.parquet"].schema.equals(MASKS_SCHEMA) and tables["points.parquet"].schema.equals(POINTS_SCHEMA)
    assert tables["hands.parquet"].schema.equals(HANDS_SCHEMA) and tables["trajectory.parquet"].schema.equals(
        ANCHOR_TRAJECTORY_SCHEMA
    )
    assert all(len(t) == 48 for t in tables.values())
    assert tables["hands.parquet"].column("detected").to_numpy(zero_copy_only=False).mean() > 0.4, (
        "MediaPipe finds the rendered hand"
    )

    iou = _mean_iou(tables["masks.parquet"], clip)
    assert iou > least_iou, f"{mask_backend}: mean IoU {iou:.2f} against the visible object"
