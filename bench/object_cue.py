"""How far the object cue (flow or ICP between consecutive frames) follows the true rotation, per clip.

    python bench/object_cue.py configs/protocol/selection.yaml configs/protocol/selection_diverse.yaml \\
        --variant icp '{"method": "icp"}' --variant flow '{}'

The runs must have finished the pointmap stage on a corpus with ground truth. Each ``--variant NAME JSON``
sets fields of ``ObjectCueParams`` (the compose stage's ``object_cue``) and recomputes the cue for every
consecutive pair. Per clip: ``gain``, ICP's turn along the true turn's axis over the true turn, summed over
the pairs (1: it follows the object; below 1: it under-turns, and the shortfall accumulates as drift);
the median per-pair error; and the object-only ARE (the cue's rotations chained from the true first one, the
rotation held where a pair has no cue). Each variant is compared with the first one per clip (mean
difference and bootstrap 95 % interval over clips). This is what an object-cue change does before any
network sees it; docs/method.md gives the figures.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def clip_rows(config_path: str, variants: dict[str, dict]) -> list[dict]:
    from scipy.spatial.transform import Rotation

    from pipeline.config import load_config
    from pipeline.plan import Plan
    from stages.decode import FRAMES, VIDEO, read_frames
    from stages.pointmap import POINTS, read_points
    from workers.compose.object_cue import GreyFrames, ObjectCueParams, object_rotations
    from workers.datasets.gt_corpus import GroundTruth
    from workers.evaluation.metrics import are_deg
    from workers.geometry.rotations import quat_to_matrix
    from workers.prompts import object_phrase

    plan = Plan(load_config(config_path))
    rows = []
    for video in plan.videos:
        reader = plan.finished_inputs(video, (FRAMES, VIDEO, POINTS), "bench/object_cue")
        if reader is None or video.gt_uri is None:
            continue
        track = read_points(reader)
        frames = read_frames(reader)
        grey = GreyFrames(frames.image, frames.intrinsics)
        truth = GroundTruth(video.gt_uri, video.video_id).poses_at(frames.source_frame_index)
        r_gt = quat_to_matrix(truth.quat_xyzw)
        true = Rotation.from_matrix(r_gt[1:] @ np.swapaxes(r_gt[:-1], -1, -2)).as_rotvec()
        turn = np.linalg.norm(true, axis=1)
        pairs = [(i, i + 1) for i in range(len(r_gt) - 1)]
        row = {"config": config_path, "video": video.video_id, "family": object_phrase(video.prompt) or "unknown"}
        for name, fields in variants.items():
            cues = object_rotations(track.points, pairs, ObjectCueParams(**fields), grey=grey)
            turns = Rotation.from_matrix(cues.rotations).as_rotvec()
            used = cues.ok & (turn > 1e-3) & truth.valid[:-1] & truth.valid[1:]
            along = (turns[used] * (true[used] / turn[used, None])).sum()
            chained = [r_gt[0]]
            for step, ok in zip(cues.rotations, cues.ok):
                chained.append((step if ok else np.eye(3)) @ chained[-1])
            row[name] = {
                "gain": float(along / max(turn[used].sum(), 1e-12)),
                "pair_error_deg": float(np.degrees(np.median(np.linalg.norm(turns[used] - true[used], axis=1)))),
                "are_deg": are_deg(r_gt[truth.valid], np.stack(chained)[truth.valid]),
            }
        rows.append(row)
        print(video.video_id, row["family"], {k: round(row[k]["are_deg"], 2) for k in variants}, flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="+", help="run configs that finished pointmap on corpora with ground truth")
    parser.add_argument(
        "--variant", nargs=2, action="append", metavar=("NAME", "JSON"), help="ObjectCueParams fields (repeatable)"
    )
    parser.add_argument("--out", help="write the per-clip rows as JSON here")
    args = parser.parse_args()
    from workers.evaluation.report import paired_interval

    variants = {name: json.loads(fields) for name, fields in (args.variant or [("shipped", "{}")])}
    rows = [row for config in args.config for row in clip_rows(config, variants)]
    if not rows:
        raise SystemExit("no clip with ground truth and a finished pointmap stage")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)
    first = next(iter(variants))
    print(f"\n{len(rows)} clips; each variant against {first} per clip (mean difference, 95 % interval)")
    for name in variants:
        gain, error, are = (np.array([r[name][key] for r in rows]) for key in ("gain", "pair_error_deg", "are_deg"))
        line = f"{name:12s} gain {gain.mean():.2f}  pair error {error.mean():.2f} deg  object-only ARE {are.mean():.2f}"
        if name != first:
            difference = are - np.array([r[first]["are_deg"] for r in rows])
            low, high = paired_interval(difference)
            line += f"  ({difference.mean():+.2f} [{low:+.2f}, {high:+.2f}], better on {(difference < 0).sum()})"
        print(line)


if __name__ == "__main__":
    main()
