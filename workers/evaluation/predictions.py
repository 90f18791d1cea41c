"""Predicted trajectories to evaluate: from a directory of tables or from a pipeline run's store.

A prediction directory holds ``<video_id>/trajectory.parquet`` (``TRAJECTORY_SCHEMA``) and,
optionally, ``<video_id>/pairs.parquet`` (``PAIRS_SCHEMA``). A run is named by its config file:
the final trajectory is the output of the last configured per-video stage that writes
``trajectory.parquet``, the rotation cues that of the last one that writes ``pairs.parquet``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import pyarrow as pa
import pyarrow.parquet as pq

TRAJECTORY_FILE = "trajectory.parquet"
PAIRS_FILE = "pairs.parquet"


@dataclass
class PredictedVideo:
    final: pa.Table
    """The pipeline's output trajectory (TRAJECTORY_SCHEMA)."""
    pairs: pa.Table | None = None
    """Per-pair rotation cues (PAIRS_SCHEMA), when the run has them."""
    pairs_trajectory: pa.Table | None = None
    """The trajectory written next to ``pairs`` (its first rotation and translations seed the variants)."""


def load_prediction_dir(path: str) -> dict[str, PredictedVideo]:
    videos = {}
    for name in sorted(os.listdir(path)):
        folder = os.path.join(path, name)
        trajectory = os.path.join(folder, TRAJECTORY_FILE)
        if not os.path.isfile(trajectory):
            continue
        final = pq.read_table(trajectory)
        pairs_path = os.path.join(folder, PAIRS_FILE)
        pairs = pq.read_table(pairs_path) if os.path.isfile(pairs_path) else None
        videos[name] = PredictedVideo(final=final, pairs=pairs, pairs_trajectory=final if pairs is not None else None)
    if not videos:
        raise FileNotFoundError(f"{path!r} holds no <video_id>/{TRAJECTORY_FILE}")
    return videos


def load_prediction_run(config_path: str) -> dict[str, PredictedVideo]:
    from pipeline.config import load_config
    from pipeline.plan import Plan

    plan = Plan(load_config(config_path))
    stages = plan.graph.video_stages
    final_stage = next((s for s in reversed(stages) if TRAJECTORY_FILE in s.cls.outputs), None)
    pairs_stage = next((s for s in reversed(stages) if PAIRS_FILE in s.cls.outputs), None)
    if final_stage is None:
        raise ValueError(f"{config_path}: no configured stage writes {TRAJECTORY_FILE}; nothing to evaluate")
    videos = {}
    for video in plan.videos:
        slots = plan.video_slots(video)
        final_slot = slots[final_stage.name]
        if plan.completion(final_slot) is None:
            continue
        final = plan.artifacts(final_slot).read_table(TRAJECTORY_FILE)
        pairs = pairs_trajectory = None
        if pairs_stage is not None and plan.completion(slots[pairs_stage.name]) is not None:
            artifacts = plan.artifacts(slots[pairs_stage.name])
            pairs = artifacts.read_table(PAIRS_FILE)
            pairs_trajectory = artifacts.read_table(TRAJECTORY_FILE) if TRAJECTORY_FILE in pairs_stage.cls.outputs else final
        videos[video.video_id] = PredictedVideo(final=final, pairs=pairs, pairs_trajectory=pairs_trajectory)
    if not videos:
        raise FileNotFoundError(f"{config_path}: no video has a finished {final_stage.name!r} output; run it first")
    return videos


def load_predictions(source: str) -> dict[str, PredictedVideo]:
    """``source`` is a run config (.yaml / .yml) or a prediction directory."""
    if os.path.isfile(source) and source.endswith((".yaml", ".yml")):
        return load_prediction_run(source)
    if os.path.isdir(source):
        return load_prediction_dir(source)
    raise FileNotFoundError(f"--pred {source!r} is neither a run config (.yaml) nor a prediction directory")
