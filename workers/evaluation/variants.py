"""The method variants of the paper's ablation, rebuilt from one run's per-pair rotation cues.

Every variant chains relative rotations from the run's first-frame rotation, ``R_(k+1) = dR_k R_k``
(camera-frame relative rotations), and keeps the run's translations (centroid plus residual):

- ``object_only``: alpha = 0, the ICP rotation (identity where ICP had too few points);
- ``hand_only``: alpha = 1, the weighted-Procrustes rotation;
- ``fixed_alpha_0.5``: SLERP halfway (the hand rotation where ICP had too few points);
- ``learned_alpha``: the fused rotations as written (the network's alpha and joint weights), chained,
  without re-anchoring or smoothing: the like-for-like comparison with the three above;
- ``full``: the pipeline's final output as written (learned alpha, re-anchoring, smoothing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workers.evaluation.predictions import PredictedVideo
from workers.formats import column_array
from workers.geometry.rotations import quat_to_matrix, slerp

VARIANTS = ("object_only", "hand_only", "fixed_alpha_0.5", "learned_alpha", "full")
BASELINES = ("object_only", "hand_only", "fixed_alpha_0.5")
VARIANT_LABELS = {
    "object_only": "object only (alpha=0)",
    "hand_only": "hand only (alpha=1)",
    "fixed_alpha_0.5": "fixed alpha=0.5",
    "learned_alpha": "learned alpha",
    "full": "full pipeline",
}
IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Trajectory:
    source_frame_index: np.ndarray  # (T,)
    rotations: np.ndarray  # (T, 3, 3)
    translations: np.ndarray  # (T, 3)
    valid: np.ndarray  # (T,)


def trajectory_from_table(table) -> Trajectory:
    return Trajectory(
        source_frame_index=table.column("source_frame_index").to_numpy(),
        rotations=quat_to_matrix(column_array(table, "quat_xyzw", (4,))),
        translations=column_array(table, "t_xyz_m", (3,)),
        valid=table.column("valid").to_numpy(zero_copy_only=False),
    )


def _chain(first: np.ndarray, relative_xyzw: np.ndarray) -> np.ndarray:
    rotations = [first]
    for step in quat_to_matrix(relative_xyzw):
        rotations.append(step @ rotations[-1])
    return np.stack(rotations)


def build_variants(pred: PredictedVideo) -> dict[str, Trajectory]:
    """Every variant this prediction supports: all four with pairs, else only ``full``."""
    out = {"full": trajectory_from_table(pred.final)}
    if pred.pairs is None or pred.pairs_trajectory is None:
        return out
    base = trajectory_from_table(pred.pairs_trajectory)
    pairs = pred.pairs.sort_by("frame_index")
    frame_index = pred.pairs_trajectory.column("frame_index").to_numpy()
    starts = pairs.column("frame_index").to_numpy()
    if len(starts) != len(frame_index) - 1 or not np.array_equal(starts, frame_index[:-1]):
        raise ValueError("pairs.parquet must hold one row per consecutive pair of the trajectory's frames")
    q_obj = column_array(pairs, "q_obj_xyzw", (4,))
    q_hand = column_array(pairs, "q_hand_xyzw", (4,))
    obj_valid = pairs.column("obj_valid").to_numpy(zero_copy_only=False)
    relative = {
        "object_only": np.where(obj_valid[:, None], q_obj, IDENTITY_XYZW),
        "hand_only": q_hand,
        "fixed_alpha_0.5": np.where(obj_valid[:, None], slerp(q_obj, q_hand, 0.5), q_hand),
        "learned_alpha": column_array(pairs, "q_fused_xyzw", (4,)),
    }
    for name, steps in relative.items():
        out[name] = Trajectory(base.source_frame_index, _chain(base.rotations[0], steps), base.translations, base.valid)
    return out
