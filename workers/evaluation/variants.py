"""The method variants of the paper's ablation, rebuilt from one run's per-pair rotation cues.

Every variant chains relative rotations from the run's first-frame rotation, ``R_(k+1) = dR_k R_k``
(camera-frame relative rotations), and keeps the run's translations (centroid plus residual), except
``centroid_only``. Each cue is used only on the pairs where it exists (``obj_valid``, ``hand_valid``);
a pair without any cue holds the rotation:

- ``object_only``: the ICP rotation alone (alpha = 0);
- ``hand_only``: the weighted-Procrustes rotation alone (alpha = 1);
- ``fixed_alpha_0.5``: SLERP halfway where both cues exist, the one that exists elsewhere (the object cue
  with its blind turns filled by the hand, ``q_obj_filled_xyzw``, as the learned fusion blends it);
- ``constant_alpha``: the same with a constant alpha chosen on a selection corpus (``compose eval --select-*``);
- ``learned_alpha``: the fused rotations as written (the network's alpha and joint weights), chained,
  without re-anchoring or smoothing: the like-for-like comparison with the rows above;
- ``centroid_only``: the learned rotations with the point cloud's centroid as the translation;
- ``with_residual``: the learned rotations with the centroid plus the network's residual (what compose's
  ``residual`` switch adds), so the two translations are compared whatever the run chose;
- ``full``: the pipeline's final output as written (learned alpha, re-anchoring, smoothing).

Where the run's rolling cue found the object rolling on the support plane (``pairs.parquet``'s ``rolling``),
every rebuilt variant takes its turn about the rolling axis, as the learned fusion did
(``workers.geometry.rolling``): the rows compare fusions, not whether a row knew of the roll.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workers.compose.fusion import cue_alpha
from workers.evaluation.predictions import PredictedVideo
from workers.formats import column_array
from workers.geometry.rolling import Rolls, with_rolled_turns
from workers.geometry.rotations import matrix_to_quat, quat_to_matrix, slerp

VARIANTS = (
    "object_only",
    "hand_only",
    "fixed_alpha_0.5",
    "constant_alpha",
    "learned_alpha",
    "centroid_only",
    "with_residual",
    "full",
)
BASELINES = ("object_only", "hand_only", "fixed_alpha_0.5", "constant_alpha")
SINGLE_CUES = ("object_only", "hand_only")
VARIANT_LABELS = {
    "object_only": "object only (alpha=0)",
    "hand_only": "hand only (alpha=1)",
    "fixed_alpha_0.5": "fixed alpha=0.5",
    "constant_alpha": "constant alpha (selected)",
    "learned_alpha": "learned alpha",
    "centroid_only": "learned, centroid t",
    "with_residual": "learned, residual t",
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


def fused_steps(q_obj: np.ndarray, obj_ok: np.ndarray, q_hand: np.ndarray, hand_ok: np.ndarray, alpha) -> np.ndarray:
    """(P, 4) relative rotations fused with ``alpha`` under the missing-cue rule (identity with no cue)."""
    used = cue_alpha(np.broadcast_to(np.asarray(alpha, np.float64), obj_ok.shape), obj_ok, hand_ok)
    steps = slerp(q_obj, q_hand, used)
    return np.where((obj_ok | hand_ok)[:, None], steps, IDENTITY_XYZW)


def written_rolls(pairs) -> Rolls | None:
    """The rolling cue as compose wrote it in ``pairs.parquet`` (None for a run from before it)."""
    if "rolling" not in pairs.column_names:
        return None
    return Rolls(
        rolling=pairs.column("rolling").to_numpy(zero_copy_only=False).astype(bool),
        axes=column_array(pairs, "roll_axis", (3,)),
        rotations=quat_to_matrix(column_array(pairs, "q_roll_xyzw", (4,))),
    )


def rolled(steps: np.ndarray, rolls: Rolls | None) -> np.ndarray:
    """(P, 4) relative rotations with the rolling cue's turn about the rolling axis where the object rolls."""
    if rolls is None or not rolls.rolling.any():
        return steps
    return matrix_to_quat(with_rolled_turns(quat_to_matrix(steps), rolls))


def _interpolated(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    if valid.all() or not valid.any():
        return values
    positions = np.arange(len(values))
    return np.stack([np.interp(positions, positions[valid], values[valid, k]) for k in range(values.shape[1])], axis=1)


def build_variants(pred: PredictedVideo, constant_alpha: float | None = None) -> dict[str, Trajectory]:
    """Every variant this prediction supports: all of them with pairs (``constant_alpha`` only when given),
    else only ``full``."""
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
    # the fusion baselines blend what the learned fusion blends: ICP with its blind turns filled by the hand
    q_fusable = column_array(pairs, "q_obj_filled_xyzw", (4,)) if "q_obj_filled_xyzw" in pairs.column_names else q_obj
    q_hand = column_array(pairs, "q_hand_xyzw", (4,))
    obj_ok = pairs.column("obj_valid").to_numpy(zero_copy_only=False).astype(bool)
    hand_ok = (
        pairs.column("hand_valid").to_numpy(zero_copy_only=False).astype(bool)
        if "hand_valid" in pairs.column_names
        else np.ones(len(pairs), bool)
    )
    never = np.zeros(len(pairs), bool)
    rolls = written_rolls(pairs)
    relative = {
        "object_only": rolled(fused_steps(q_obj, obj_ok, q_hand, never, 0.0), rolls),
        "hand_only": rolled(fused_steps(q_obj, never, q_hand, hand_ok, 1.0), rolls),
        "fixed_alpha_0.5": rolled(fused_steps(q_fusable, obj_ok, q_hand, hand_ok, 0.5), rolls),
        "learned_alpha": column_array(pairs, "q_fused_xyzw", (4,)),
    }
    if constant_alpha is not None:
        relative["constant_alpha"] = rolled(fused_steps(q_fusable, obj_ok, q_hand, hand_ok, constant_alpha), rolls)
    for name, steps in relative.items():
        out[name] = Trajectory(base.source_frame_index, _chain(base.rotations[0], steps), base.translations, base.valid)
    if pred.translation is not None:
        observed = pred.translation.column("observed").to_numpy(zero_copy_only=False).astype(bool)
        centroid = column_array(pred.translation, "centroid_xyz_m", (3,))
        delta = column_array(pred.translation, "delta_xyz_m", (3,))
        learned = out["learned_alpha"]
        for name, t in (("centroid_only", centroid), ("with_residual", centroid + delta)):
            out[name] = Trajectory(base.source_frame_index, learned.rotations, _interpolated(t, observed), base.valid)
    return out
