"""``compose eval``: score every method variant on every ground-truth corpus, like the paper's Table 1.

Predicted frames are matched to ground truth by source frame index; frames where either side is
invalid are left out. Per dataset and variant, each metric is the mean over videos.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from workers.datasets.gt_corpus import GTPoses
from workers.evaluation.metrics import METRIC_NAMES, trajectory_errors
from workers.evaluation.predictions import PredictedVideo
from workers.evaluation.variants import BASELINES, VARIANT_LABELS, VARIANTS, build_variants
from workers.geometry.rotations import quat_to_matrix

COLUMN_TITLES = {"rre_deg": "RRE", "rte": "RTE", "are_deg": "ARE", "ate": "ATE", "tcc_r": "TCC_R", "tcc_t": "TCC_T"}
LOWER_IS_BETTER = ("rre_deg", "rte", "are_deg", "ate")


@dataclass
class EvalReport:
    datasets: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    """datasets[name][variant] = {metric: mean, "videos": count}"""
    videos: list[dict] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"datasets": self.datasets, "videos": self.videos, "skipped": self.skipped}

    def render(self) -> str:
        lines = []
        for name, variants in self.datasets.items():
            lines.append(f"== {name} ==")
            lines.append(
                f"{'variant':<24}" + "".join(f"{COLUMN_TITLES[m]:>9}" for m in METRIC_NAMES) + f"{'videos':>8}"
            )
            for variant in VARIANTS:
                if variant not in variants:
                    continue
                row = variants[variant]
                lines.append(
                    f"{VARIANT_LABELS[variant]:<24}"
                    + "".join(f"{row[m]:>9.3f}" for m in METRIC_NAMES)
                    + f"{int(row['videos']):>8}"
                )
            lines.extend(_comparison(variants))
        for item in self.skipped:
            lines.append(f"skipped: {item}")
        return "\n".join(lines)


def _comparison(variants: dict[str, dict[str, float]]) -> list[str]:
    """The learned fusion against the best fixed-alpha baseline, and the full pipeline against the best other."""
    lines = []
    for subject, pool, title in (
        ("learned_alpha", BASELINES, "learned alpha vs best fixed"),
        ("full", tuple(v for v in VARIANTS if v != "full"), "full vs best other"),
    ):
        if subject not in variants:
            continue
        for metric in ("rre_deg", "are_deg"):
            others = {v: variants[v][metric] for v in pool if v in variants and math.isfinite(variants[v][metric])}
            if not others:
                continue
            best = min(others, key=others.get)
            value, other = variants[subject][metric], others[best]
            change = value - other
            tolerance = 1e-9 * max(1.0, abs(other))
            verdict = "better" if change < -tolerance else "worse" if change > tolerance else "equal"
            percent = f", {100.0 * change / other:+.1f}%" if abs(other) > tolerance else ""
            lines.append(
                f"  {title} ({VARIANT_LABELS[best]}): {COLUMN_TITLES[metric]} "
                f"{value:.3f} vs {other:.3f} ({change:+.3f}{percent}: {verdict})"
            )
    return lines


def evaluate(predictions: dict[str, PredictedVideo], truths: dict[str, dict[str, GTPoses]]) -> EvalReport:
    """Score every prediction against ``truths[dataset][video_id]``; one column group per dataset."""
    report = EvalReport()
    for name, poses_by_video in truths.items():
        per_variant: dict[str, list[dict]] = {}
        for video_id, pred in sorted(predictions.items()):
            gt = poses_by_video.get(video_id)
            if gt is None:
                continue
            gt_by_frame = {int(f): i for i, f in enumerate(gt.frame_index)}
            for variant, trajectory in build_variants(pred).items():
                rows = [
                    (k, gt_by_frame[int(f)])
                    for k, f in enumerate(trajectory.source_frame_index)
                    if int(f) in gt_by_frame and trajectory.valid[k] and gt.valid[gt_by_frame[int(f)]]
                ]
                if len(rows) < 2:
                    report.skipped.append(f"{name}/{video_id}/{variant}: fewer than 2 frames valid in both")
                    continue
                pred_idx, gt_idx = (np.array(x) for x in zip(*rows))
                errors = trajectory_errors(
                    trajectory.rotations[pred_idx],
                    trajectory.translations[pred_idx],
                    quat_to_matrix(gt.quat_xyzw[gt_idx]),
                    gt.t_xyz_m[gt_idx],
                )
                record = {"dataset": name, "video_id": video_id, "variant": variant, **errors.as_dict()}
                report.videos.append(record)
                per_variant.setdefault(variant, []).append(record)
        if per_variant:
            report.datasets[name] = {
                variant: {**{m: _nanmean([r[m] for r in records]) for m in METRIC_NAMES}, "videos": len(records)}
                for variant, records in per_variant.items()
            }
        else:
            report.skipped.append(f"{name}: no predicted video has ground truth there")
    return report


def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")
