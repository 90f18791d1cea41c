"""How good the weight-free masks are: per object family, against the true visible masks of synthetic clips.

    python bench/mask_quality.py data/masks/selection data/masks/selection_diverse --backend rgbd classical

Each corpus runs decode, the hands (``--hands``: ``synthetic``, the ground truth with estimator-like
noise, or ``mediapipe``) and the mask backend, in a store under ``runs/masks/``. Per clip and per family
(the object's shape): the mean IoU against the true visible-object mask over the frames where the object
is visible; ``far``: frames whose mask centroid lies more than 2 object radii from the nearest hand joint
while the hand touches the object; ``hidden_confident``: frames where under 15 % of the object is
visible but the mask scores >= 0.5 and overlaps the truth by IoU < 0.5 (a confident wrong mask);
seconds per frame of the mask stage.
Writes ``--out`` (JSON) and prints a table.

The corpora of docs/backends.md, 640x480 (``compose synth --out data/masks/NAME --size 640x480 --seed S
--videos N``, with ``--variety diverse`` for the diverse ones). Selection, where every choice is made:
``selection`` (seed 7, 8 classic clips), ``selection_diverse`` (seed 7, 12), ``selection_diverse_8``
(seed 8, 12), ``selection_diverse_10``, ``_12``, ``_14`` and ``_16`` (seeds 10 to 16, 12 each). Test,
looked at only to report: ``test_9`` and ``test_11`` (8 classic clips each), ``diverse_9``,
``diverse_11`` and ``diverse_13`` (12 each).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np
from recompute import run_recomputing

ROOT = Path(__file__).resolve().parents[1]
HIDDEN_VISIBLE_FRACTION = 0.15


def run_masks(
    corpus: Path,
    backend: str,
    store: Path,
    long_side: int = 640,
    hands: str = "synthetic",
    params: dict | None = None,
) -> float:
    """Run decode (frames scaled to ``long_side``), hands and mask (always recomputed, the backend's
    ``params`` set) on ``corpus``; returns the mask stage's seconds, summed over videos."""
    stages = {
        "decode": {"long_side": long_side},
        "hands": {"backend": {"name": hands}},
        "mask": {"backend": {"name": backend, **(params or {})}},
    }
    return run_recomputing(corpus, store, stages, "mask")


def clip_scores(config: Path) -> list[dict]:
    from pipeline.config import load_config
    from pipeline.plan import Plan
    from stages.decode import FRAMES, VIDEO, read_frames
    from stages.mask import MASKS, read_masks
    from workers.datasets.gt_corpus import GroundTruth, read_ply_vertices
    from workers.formats import GT_OBJECT_LABEL, decode_labels, resize_nearest
    from workers.geometry.camera import project

    plan = Plan(load_config(str(config)))
    rows = []
    for video in plan.videos:
        reader = plan.finished_inputs(video, (FRAMES, VIDEO, MASKS), "bench/mask_quality")
        if reader is None or video.gt_uri is None:
            continue
        frames = read_frames(reader)
        track = read_masks(reader)
        truth = GroundTruth(video.gt_uri, video.video_id)
        labels = [
            resize_nearest(decode_labels(png), frames.width, frames.height) == GT_OBJECT_LABEL
            for png in truth.labels_at(frames.source_frame_index)
        ]
        poses = truth.table("object_pose.parquet").to_pydict()
        take = frames.source_frame_index
        joints_cam, joints_ok, _ = truth.hands_at(take)
        joints_px = project(joints_cam, frames.intrinsics)
        vertices = read_ply_vertices(str(Path(video.gt_uri) / "object_mesh.ply"))
        radius_m = float(np.linalg.norm(vertices - vertices.mean(axis=0), axis=1).max())
        depth_m = np.array(poses["t_xyz_m"])[take][:, 2]
        radius_px = frames.intrinsics[0] * radius_m / depth_m
        visible = np.array(poses["visible_fraction"])[take]
        contact = np.array(poses["contact"])[take]
        ious, far, hidden_confident = [], 0, 0
        for k, (mask, gt) in enumerate(zip(track.masks, labels)):
            iou = 0.0 if mask is None else float((mask & gt).sum() / max(1, (mask | gt).sum()))
            if gt.sum() >= 100:
                ious.append(iou)
            if visible[k] < HIDDEN_VISIBLE_FRACTION and track.scores[k] >= 0.5 and iou < 0.5:
                hidden_confident += 1
            if mask is not None and contact[k] and joints_ok[k]:
                ys, xs = np.nonzero(mask)
                gap = np.linalg.norm(joints_px[k] - [xs.mean(), ys.mean()], axis=1).min()
                far += int(gap > 2 * radius_px[k])
        rows.append(
            {
                "video": video.video_id,
                "family": str(poses["shape"][0]),
                "motion": str(poses["motion"][0]) if "motion" in poses else "carry",
                "frames": len(labels),
                "mean_iou": float(np.mean(ious)) if ious else float("nan"),
                "far": far,
                "hidden_confident": hidden_confident,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("corpora", nargs="+", type=Path)
    parser.add_argument("--backend", nargs="+", default=["rgbd", "classical"])
    parser.add_argument("--hands", default="synthetic", help="the hands backend: synthetic or mediapipe")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "masks" / "mask_quality.json")
    args = parser.parse_args()
    results = {}
    for corpus in args.corpora:
        for backend in args.backend:
            store = ROOT / "runs" / "masks" / corpus.name / f"{backend}_{args.hands}"
            seconds = run_masks(corpus.resolve(), backend, store, hands=args.hands)
            rows = clip_scores(store / "run.yaml")
            frames = sum(r["frames"] for r in rows)
            results[f"{corpus.name}/{backend}"] = {"rows": rows, "seconds_per_frame": seconds / max(1, frames)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1))
    for name, result in results.items():
        rows = result["rows"]
        print(f"\n{name}: {result['seconds_per_frame'] * 1000:.0f} ms/frame (0 when cached)")
        families = sorted({r["family"] for r in rows})
        for family in families:
            values = [r["mean_iou"] for r in rows if r["family"] == family]
            print(
                f"  {family:8s} IoU {statistics.fmean(values):.3f} over {len(values)} clips "
                f"(min {min(values):.3f}); far {sum(r['far'] for r in rows if r['family'] == family)}, "
                f"hidden_confident {sum(r['hidden_confident'] for r in rows if r['family'] == family)}"
            )
        print(f"  all      IoU {statistics.fmean(r['mean_iou'] for r in rows):.3f} over {len(rows)} clips")


if __name__ == "__main__":
    main()
