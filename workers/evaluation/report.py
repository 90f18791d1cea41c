"""``compose eval``: score every method variant on every ground-truth corpus, like the paper's Table 1,
with the statistics a small corpus needs before a difference is believed.

Predicted frames are matched to ground truth by source frame index; frames where either side is
invalid are left out. Per dataset and variant, each metric is the mean over videos. Then, per clip,
the learned fusion is compared with every other variant (and the full pipeline with the learned
fusion): the mean difference (subject minus other; negative is better for RRE / RTE / ARE / ATE)
with a paired bootstrap 95 % interval over clips, and on how many clips the subject is better. Per
object family (the object phrase of each video's prompt) the mean ARE and RRE of every variant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from workers.compose.confidence import CONFIDENT
from workers.datasets.gt_corpus import GTPoses
from workers.evaluation.metrics import METRIC_NAMES, align_rotations_first_frame, trajectory_errors
from workers.evaluation.predictions import PredictedVideo
from workers.evaluation.variants import (
    BASELINES,
    VARIANT_LABELS,
    VARIANTS,
    Trajectory,
    build_variants,
    trajectory_from_table,
)
from workers.geometry.rotations import quat_to_matrix, rotation_angle

COLUMN_TITLES = {"rre_deg": "RRE", "rte": "RTE", "are_deg": "ARE", "ate": "ATE", "tcc_r": "TCC_R", "tcc_t": "TCC_T"}
LOWER_IS_BETTER = ("rre_deg", "rte", "are_deg", "ate")
PAIRED_METRICS = ("are_deg", "rre_deg", "ate")
BOOTSTRAP_DRAWS = 10_000


@dataclass
class TruthSet:
    """A corpus's ground truth: the object poses per video, and each video's object family."""

    poses: dict[str, GTPoses]
    families: dict[str, str] = field(default_factory=dict)


def paired_interval(
    differences: np.ndarray, draws: int = BOOTSTRAP_DRAWS, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Bootstrap interval of the mean of paired per-clip differences (clips resampled with replacement, seeded)."""
    values = np.asarray(differences, np.float64)
    if len(values) == 0:
        return math.nan, math.nan
    means = values[np.random.default_rng(seed).integers(0, len(values), (draws, len(values)))].mean(axis=1)
    low, high = np.quantile(means, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(low), float(high)


@dataclass
class EvalReport:
    datasets: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    """datasets[name][variant] = {metric: mean, "videos": count}"""
    comparisons: dict[str, list[dict]] = field(default_factory=dict)
    """comparisons[name] = [{subject, other, metric, mean_diff, ci95, subject_better, clips}]"""
    families: dict[str, dict[str, dict[str, dict[str, float]]]] = field(default_factory=dict)
    """families[name][family][variant] = {"are_deg", "rre_deg", "videos"}"""
    videos: list[dict] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    constant_alpha: float | None = None
    confidence: dict[str, dict[str, float]] = field(default_factory=dict)
    """confidence[name]: how the final trajectory's per-frame confidence separates good frames from bad
    (``confidence_summary``), where the trajectory carries one."""

    def to_json(self) -> dict:
        return {
            "datasets": self.datasets,
            "confidence": self.confidence,
            "comparisons": self.comparisons,
            "families": self.families,
            "constant_alpha": self.constant_alpha,
            "videos": self.videos,
            "skipped": self.skipped,
        }

    def render(self) -> str:
        lines = []
        for name, variants in self.datasets.items():
            lines.append(f"== {name} ==")
            lines.append(
                f"{'variant':<28}" + "".join(f"{COLUMN_TITLES[m]:>9}" for m in METRIC_NAMES) + f"{'videos':>8}"
            )
            for variant in VARIANTS:
                if variant not in variants:
                    continue
                row = variants[variant]
                label = VARIANT_LABELS[variant] + (f" {self.constant_alpha:.1f}" if variant == "constant_alpha" else "")
                lines.append(
                    f"{label:<28}" + "".join(f"{row[m]:>9.3f}" for m in METRIC_NAMES) + f"{int(row['videos']):>8}"
                )
            lines.extend(_best_other(variants))
            lines.extend(_paired_lines(self.comparisons.get(name, [])))
            lines.extend(_family_lines(self.families.get(name, {})))
            lines.extend(_confidence_lines(self.confidence.get(name)))
        for item in self.skipped:
            lines.append(f"skipped: {item}")
        return "\n".join(lines)


def _best_other(variants: dict[str, dict[str, float]]) -> list[str]:
    """The learned fusion against the best constant-alpha baseline, and the full pipeline against the best other."""
    lines = []
    rotation_variants = tuple(v for v in VARIANTS if v not in ("full", "centroid_only", "with_residual"))
    for subject, pool, title in (
        ("learned_alpha", BASELINES, "learned alpha vs best fixed"),
        ("full", rotation_variants, "full vs best other"),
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


def _paired_lines(comparisons: list[dict]) -> list[str]:
    if not comparisons:
        return []
    lines = ["  paired per clip (subject - other; 95 % bootstrap interval; clips where the subject is better):"]
    for c in comparisons:
        low, high = c["ci95"]
        lines.append(
            f"    {VARIANT_LABELS[c['subject']]} vs {VARIANT_LABELS[c['other']]}: {COLUMN_TITLES[c['metric']]} "
            f"{c['mean_diff']:+.3f} [{low:+.3f}, {high:+.3f}], better on {c['subject_better']} of {c['clips']}, "
            f"over 10 % worse on {c.get('subject_worse_by_10pct', 0)}"
        )
    return lines


def _confidence_lines(summary: dict[str, float] | None) -> list[str]:
    if not summary:
        return []
    return [
        f"  per-frame confidence (full): {summary['confident_share']:.0%} of {int(summary['frames'])} frames "
        f"confident; median rotation error {summary['median_error_confident_deg']:.2f} deg there vs "
        f"{summary['median_error_doubtful_deg']:.2f} elsewhere (ratio {summary['ratio']:.2f}); "
        f"observed / predicted error, median {summary['observed_over_predicted']:.2f}"
    ]


def _family_lines(families: dict[str, dict[str, dict[str, float]]]) -> list[str]:
    if not families:
        return []
    shown = [
        v for v in VARIANTS if v not in ("centroid_only", "with_residual") and any(v in f for f in families.values())
    ]
    lines = [
        "  ARE per object family (clips):",
        "    " + f"{'family':<18}" + "".join(f"{VARIANT_LABELS[v][:16]:>18}" for v in shown),
    ]
    for family, variants in sorted(families.items()):
        count = max(int(r["videos"]) for r in variants.values())
        lines.append(
            "    "
            + f"{family[:13] + f' ({count})':<18}"
            + "".join(f"{variants[v]['are_deg']:>18.2f}" if v in variants else f"{'-':>18}" for v in shown)
        )
    return lines


def matched_frames(trajectory: Trajectory, gt: GTPoses) -> tuple[np.ndarray, np.ndarray] | None:
    """(prediction rows, ground-truth rows) of the source frames valid in both, or None where fewer than 2 are."""
    gt_by_frame = {int(f): i for i, f in enumerate(gt.frame_index)}
    rows = [
        (k, gt_by_frame[int(f)])
        for k, f in enumerate(trajectory.source_frame_index)
        if int(f) in gt_by_frame and trajectory.valid[k] and gt.valid[gt_by_frame[int(f)]]
    ]
    if len(rows) < 2:
        return None
    pred_idx, gt_idx = (np.array(x) for x in zip(*rows))
    return pred_idx, gt_idx


def score_video(
    pred: PredictedVideo, gt: GTPoses, constant_alpha: float | None = None
) -> dict[str, dict[str, float] | str]:
    """Per variant the metrics of one video (or, where fewer than 2 frames are valid in both, the reason)."""
    out: dict[str, dict[str, float] | str] = {}
    for variant, trajectory in build_variants(pred, constant_alpha).items():
        matched = matched_frames(trajectory, gt)
        if matched is None:
            out[variant] = "fewer than 2 frames valid in both"
            continue
        pred_idx, gt_idx = matched
        out[variant] = trajectory_errors(
            trajectory.rotations[pred_idx],
            trajectory.translations[pred_idx],
            quat_to_matrix(gt.quat_xyzw[gt_idx]),
            gt.t_xyz_m[gt_idx],
        ).as_dict()
    return out


def confidence_frames(pred: PredictedVideo, gt: GTPoses) -> np.ndarray | None:
    """(F, 3): per matched frame of the final trajectory, its absolute rotation error (deg, aligned at the
    first frame as ARE is), its confidence and its predicted error; None without a confidence column."""
    if "confidence" not in pred.final.column_names:
        return None
    trajectory = trajectory_from_table(pred.final)
    matched = matched_frames(trajectory, gt)
    if matched is None:
        return None
    pred_idx, gt_idx = matched
    r_gt = quat_to_matrix(gt.quat_xyzw[gt_idx])
    r_pred = align_rotations_first_frame(trajectory.rotations[pred_idx], r_gt)
    errors = np.degrees(rotation_angle(np.swapaxes(r_gt, -1, -2) @ r_pred))
    confidence = pred.final.column("confidence").to_numpy()[pred_idx]
    sigma = pred.final.column("rotation_sigma_deg").to_numpy()[pred_idx]
    return np.stack([errors, confidence, sigma], axis=1)


def confidence_summary(frames: np.ndarray, threshold: float = CONFIDENT) -> dict[str, float]:
    """Whether confidence separates good frames from bad over a corpus: the median error of confident frames
    (confidence >= ``threshold``) and of the others, their ratio, and the median observed / predicted error
    (frame 0 left out: aligned, it has no error)."""
    errors, confidence, sigma = frames[:, 0], frames[:, 1], frames[:, 2]
    confident = confidence >= threshold
    good = float(np.median(errors[confident])) if confident.any() else math.nan
    bad = float(np.median(errors[~confident])) if (~confident).any() else math.nan
    positive = sigma > 1e-9
    return {
        "frames": float(len(errors)),
        "confident_share": float(confident.mean()),
        "median_error_confident_deg": good,
        "median_error_doubtful_deg": bad,
        "ratio": good / bad if bad and math.isfinite(bad) and bad > 0 else math.nan,
        "observed_over_predicted": float(np.median(errors[positive] / sigma[positive])) if positive.any() else math.nan,
    }


def evaluate(
    predictions: dict[str, PredictedVideo], truths: dict[str, TruthSet], constant_alpha: float | None = None
) -> EvalReport:
    """Score every prediction against ``truths[dataset]``; one column group per dataset."""
    report = EvalReport(constant_alpha=constant_alpha)
    for name, truth in truths.items():
        records: list[dict] = []
        confidence: list[np.ndarray] = []
        for video_id, pred in sorted(predictions.items()):
            if video_id not in truth.poses:
                continue
            if (frames := confidence_frames(pred, truth.poses[video_id])) is not None:
                confidence.append(frames)
            for variant, errors in score_video(pred, truth.poses[video_id], constant_alpha).items():
                if isinstance(errors, str):
                    report.skipped.append(f"{name}/{video_id}/{variant}: {errors}")
                    continue
                records.append(
                    {
                        "dataset": name,
                        "video_id": video_id,
                        "family": truth.families.get(video_id, "unknown"),
                        "variant": variant,
                        **errors,
                    }
                )
        if not records:
            report.skipped.append(f"{name}: no predicted video has ground truth there")
            continue
        report.videos.extend(records)
        by_variant: dict[str, list[dict]] = {}
        for record in records:
            by_variant.setdefault(record["variant"], []).append(record)
        report.datasets[name] = {
            variant: {**{m: _nanmean([r[m] for r in rows]) for m in METRIC_NAMES}, "videos": len(rows)}
            for variant, rows in by_variant.items()
        }
        report.comparisons[name] = _comparisons(by_variant)
        report.families[name] = _families(records)
        if confidence:
            report.confidence[name] = confidence_summary(np.concatenate(confidence))
    return report


def _comparisons(by_variant: dict[str, list[dict]]) -> list[dict]:
    """Per clip, the learned fusion against every constant-alpha baseline (rotation metrics: their translations
    are the same), the centroid plus the residual against the centroid alone (ATE), and the full pipeline
    against the learned fusion (all three)."""
    value = {v: {r["video_id"]: r for r in rows} for v, rows in by_variant.items()}
    plan = [("learned_alpha", v, ("are_deg", "rre_deg")) for v in BASELINES]
    plan += [("with_residual", "centroid_only", ("ate",)), ("full", "learned_alpha", PAIRED_METRICS)]
    out = []
    for subject, other, metrics in plan:
        if subject not in value or other not in value:
            continue
        clips = sorted(set(value[subject]) & set(value[other]))
        for metric in metrics:
            pairs = np.array([(value[subject][c][metric], value[other][c][metric]) for c in clips]).reshape(-1, 2)
            pairs = pairs[np.isfinite(pairs).all(axis=1)]
            diffs = pairs[:, 0] - pairs[:, 1]
            if not len(diffs):
                continue
            low, high = paired_interval(diffs)
            out.append(
                {
                    "subject": subject,
                    "other": other,
                    "metric": metric,
                    "mean_diff": float(diffs.mean()),
                    "ci95": [low, high],
                    "subject_better": int((diffs < 0).sum()),
                    "subject_worse_by_10pct": int((pairs[:, 0] > 1.1 * pairs[:, 1]).sum()),
                    "clips": len(diffs),
                }
            )
    return out


def _families(records: list[dict]) -> dict[str, dict[str, dict[str, float]]]:
    grouped: dict[str, dict[str, list[dict]]] = {}
    for r in records:
        grouped.setdefault(r["family"], {}).setdefault(r["variant"], []).append(r)
    return {
        family: {
            variant: {
                "are_deg": _nanmean([r["are_deg"] for r in rows]),
                "rre_deg": _nanmean([r["rre_deg"] for r in rows]),
                "videos": len(rows),
            }
            for variant, rows in variants.items()
        }
        for family, variants in grouped.items()
    }


def select_constant_alpha(
    selection: list[tuple[dict[str, PredictedVideo], TruthSet]],
    grid: tuple[float, ...] = tuple(np.round(np.linspace(0, 1, 11), 2)),
) -> float:
    """The constant alpha with the lowest mean ARE (ties: the lower RRE) over every video of the selection
    corpora (predictions with their ground truth): chosen there, so that the test corpora never influence it."""
    scores = {}
    for alpha in grid:
        ares, rres = [], []
        for predictions, truth in selection:
            for video_id, pred in predictions.items():
                if video_id in truth.poses:
                    errors = score_video(pred, truth.poses[video_id], float(alpha)).get("constant_alpha")
                    if isinstance(errors, dict):
                        ares.append(errors["are_deg"])
                        rres.append(errors["rre_deg"])
        if ares:
            scores[float(alpha)] = (_nanmean(ares), _nanmean(rres))
    if not scores:
        raise ValueError("no selection video has both cues and ground truth: cannot choose a constant alpha")
    return min(scores, key=lambda a: scores[a])


def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")
