"""Predicted trajectories to evaluate, and reading them from a directory of tables.

A prediction directory holds ``<video_id>/trajectory.parquet`` (``TRAJECTORY_SCHEMA``) and,
optionally, ``<video_id>/pairs.parquet`` (``PAIRS_SCHEMA``) and ``<video_id>/translation.parquet``
(``TRANSLATION_SCHEMA``). (``compose eval`` also reads a run's
store; see ``commands.evaluate``.)
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import pyarrow as pa
import pyarrow.parquet as pq

TRAJECTORY_FILE = "trajectory.parquet"
PAIRS_FILE = "pairs.parquet"
TRANSLATION_FILE = "translation.parquet"


@dataclass
class PredictedVideo:
    final: pa.Table
    """The pipeline's output trajectory (TRAJECTORY_SCHEMA)."""
    pairs: pa.Table | None = None
    """Per-pair rotation cues (PAIRS_SCHEMA), when the run has them."""
    pairs_trajectory: pa.Table | None = None
    """The trajectory written next to ``pairs`` (its first rotation and translations seed the variants)."""
    translation: pa.Table | None = None
    """Per-frame centroid and residual (TRANSLATION_SCHEMA), when the run has them."""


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
        translation_path = os.path.join(folder, TRANSLATION_FILE)
        translation = pq.read_table(translation_path) if os.path.isfile(translation_path) else None
        videos[name] = PredictedVideo(
            final=final, pairs=pairs, pairs_trajectory=final if pairs is not None else None, translation=translation
        )
    if not videos:
        raise FileNotFoundError(f"{path!r} holds no <video_id>/{TRAJECTORY_FILE}")
    return videos
