"""Predicted trajectories to evaluate, and reading them from a directory of tables.

A prediction directory holds ``<video_id>/trajectory.parquet`` (``TRAJECTORY_SCHEMA``) and,
optionally, ``<video_id>/pairs.parquet`` (``PAIRS_SCHEMA``). (``compose eval`` also reads a run's
store; see ``commands.evaluate``.)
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
