"""Every anchor segment of a run against ground truth: how wrong the chained and the direct estimate are,
and the evidence the anchor's gate sees. This is what the gate's parameters are calibrated on (on the
selection corpora only; docs/method.md).

    python bench/anchor_segments.py configs/protocol/selection.yaml \\
        --every 6 --out runs/protocol/anchor_segments_selection.csv

The run must have finished compose (the anchor stage need not have run). Rows: run (the config's name:
video ids repeat across corpora), video, family, start, end, chained_deg, direct_deg (errors of the
segment's rotation), direct_icp_deg and direct_hand_deg (the errors of each direct cue alone; the first is the
object cue's, flow or ICP),
proposed_deg, icp_proposed_deg and hand_proposed_deg (the correction the fused direct estimate and each
cue ask for), the part of each error about the blind axis, and the gate's evidence.
"""

from __future__ import annotations

import argparse
import csv
import os

import numpy as np

from pipeline.config import load_config
from pipeline.plan import Plan
from stages.anchor import pair_variances_of
from stages.compose import CHECKPOINT_KEY, INFO, NETWORK_INPUTS, PAIRS, TRAJECTORY, read_video_inputs
from workers.compose.checkpoint import load_model
from workers.compose.confidence import ConfidenceParams
from workers.compose.inference import direct_rotations
from workers.compose.object_cue import ObjectCueParams
from workers.datasets.gt_corpus import GroundTruth
from workers.formats import ComposeInfo, column_array
from workers.geometry.anchoring import segments
from workers.geometry.rotations import quat_to_matrix, rotation_angle
from workers.prompts import object_phrase


def segment_rows(
    config_path: str, every: int, confidence: ConfidenceParams = ConfidenceParams()
) -> tuple[list[dict], list[dict]]:
    """(segment rows, pair rows): every anchor segment and every consecutive pair of compose's output."""
    from scipy.spatial.transform import Rotation

    from workers.compose.evidence import frame_evidence

    plan = Plan(load_config(config_path))
    run = os.path.splitext(os.path.basename(config_path))[0]
    rows: list[dict] = []
    pair_rows: list[dict] = []
    models: dict[str, object] = {}
    for video in plan.videos:
        reader = plan.finished_inputs(video, (TRAJECTORY, PAIRS, INFO, *NETWORK_INPUTS), "bench/anchor_segments")
        if reader is None or video.gt_uri is None:
            continue
        info = reader.read_json(INFO, ComposeInfo)
        key = f"{info.checkpoint}|{info.weights_sha256}"
        if key not in models:
            models[key] = load_model(info.checkpoint, CHECKPOINT_KEY, "cpu", info.backbone_id)
        model = models[key]
        table = reader.read_table(TRAJECTORY)
        chained = quat_to_matrix(column_array(table, "quat_xyzw", (4,)))
        inputs = read_video_inputs(
            reader, model.config.crop_size, info.crop_margin, ObjectCueParams().min_points, model.config.cloud_points
        )
        truth = GroundTruth(video.gt_uri, video.video_id).poses_at(inputs.source_frame_index)
        r_gt = quat_to_matrix(truth.quat_xyzw)
        pairs = reader.read_table(PAIRS)
        fused = quat_to_matrix(column_array(pairs, "q_fused_xyzw", (4,)))
        r_obj = quat_to_matrix(column_array(pairs, "q_obj_xyzw", (4,)))
        r_hand = quat_to_matrix(column_array(pairs, "q_hand_xyzw", (4,)))
        obj_ok = pairs.column("obj_valid").to_numpy(zero_copy_only=False)
        hand_ok = pairs.column("hand_valid").to_numpy(zero_copy_only=False)
        alpha = pairs.column("alpha").to_numpy()
        observability = frame_evidence(inputs).observability
        cue_angle = np.where(obj_ok & hand_ok, np.degrees(rotation_angle(r_obj @ np.swapaxes(r_hand, -1, -2))), 0.0)
        chained_variance = pair_variances_of(pairs, observability, confidence).sum(axis=1)
        for i in range(len(pairs)):
            if truth.valid[i] and truth.valid[i + 1]:
                true = r_gt[i + 1] @ r_gt[i].T
                pair_rows.append(
                    {
                        "run": run,
                        "video": video.video_id,
                        "frame": i,
                        "error_deg": float(np.degrees(rotation_angle(fused[i] @ true.T))),
                        "true_deg": float(np.degrees(rotation_angle(true))),
                        "object_ok": bool(obj_ok[i]),
                        "hand_ok": bool(hand_ok[i]),
                        "alpha": float(alpha[i]),
                        "cue_angle_deg": float(cue_angle[i]),
                        "variance": float(chained_variance[i]),
                        "observability": float(min(observability[i], observability[i + 1])),
                    }
                )
        spans = segments(len(table), every)
        if not spans:
            continue
        init = np.stack([chained[e] @ chained[s].T for s, e in spans])
        direct = direct_rotations(model, inputs, spans, init)
        for k, (s, e) in enumerate(spans):
            if not (truth.valid[s] and truth.valid[e]):
                continue
            true = r_gt[e] @ r_gt[s].T
            ev = direct.evidence[k]
            chained_error = Rotation.from_matrix(init[k] @ true.T).as_rotvec()
            direct_error = Rotation.from_matrix(direct.rotations[k] @ true.T).as_rotvec()
            axis = ev.blind_axis if ev.blind_axis is not None else np.zeros(3)
            rows.append(
                {
                    "run": run,
                    "video": video.video_id,
                    "family": object_phrase(video.prompt) or "unknown",
                    "start": s,
                    "end": e,
                    "chained_deg": float(np.degrees(np.linalg.norm(chained_error))),
                    "direct_deg": float(np.degrees(np.linalg.norm(direct_error))),
                    "direct_icp_deg": (
                        float(np.degrees(rotation_angle(direct.object_rotations[k] @ true.T)))
                        if ev.object_ok
                        else np.nan
                    ),
                    "direct_hand_deg": (
                        float(np.degrees(rotation_angle(direct.hand_rotations[k] @ true.T))) if ev.hand_ok else np.nan
                    ),
                    "proposed_deg": float(np.degrees(rotation_angle(direct.rotations[k] @ init[k].T))),
                    "icp_proposed_deg": float(np.degrees(rotation_angle(direct.object_rotations[k] @ init[k].T))),
                    "hand_proposed_deg": float(np.degrees(rotation_angle(direct.hand_rotations[k] @ init[k].T))),
                    "chained_blind_deg": float(np.degrees(abs(chained_error @ axis))),
                    "direct_blind_deg": float(np.degrees(abs(direct_error @ axis))),
                    "true_deg": float(np.degrees(rotation_angle(true))),
                    **{f"chained_error_{a}": float(np.degrees(v)) for a, v in zip("xyz", chained_error)},
                    **{f"direct_error_{a}": float(np.degrees(v)) for a, v in zip("xyz", direct_error)},
                    **{f"blind_axis_{a}": float(v) for a, v in zip("xyz", axis)},
                    "chained_variance": float(chained_variance[s:e].sum()),
                    "object_ok": ev.object_ok,
                    "hand_ok": ev.hand_ok,
                    "icp_fitness": ev.icp_fitness,
                    "icp_residual": ev.icp_residual,
                    "alpha": ev.alpha,
                    "observability": ev.observability,
                    "cue_angle_deg": ev.cue_angle_deg,
                    "articulation": ev.articulation,
                }
            )
    return rows, pair_rows


def write_csv(path: str, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="+", help="run configs that have finished compose")
    parser.add_argument("--every", type=int, default=6, help="anchor segment length K")
    parser.add_argument("--out", required=True, help="CSV of one row per segment")
    parser.add_argument("--pairs-out", help="CSV of one row per consecutive pair (the confidence's calibration)")
    args = parser.parse_args()
    rows, pair_rows = [], []
    for config in args.config:
        segment, pair = segment_rows(config, args.every)
        rows += segment
        pair_rows += pair
    if not rows:
        raise SystemExit("no segment with ground truth: run compose on a corpus with gt_uri first")
    write_csv(args.out, rows)
    if args.pairs_out:
        write_csv(args.pairs_out, pair_rows)
    chained = np.array([r["chained_deg"] for r in rows])
    direct = np.array([r["direct_deg"] for r in rows])
    print(f"{len(rows)} segments: chained error median {np.median(chained):.2f} deg, direct {np.median(direct):.2f}")
    print(f"direct better on {np.mean(direct < chained):.0%}; more than 10 deg off on {np.mean(direct > 10):.0%}")


if __name__ == "__main__":
    main()
