"""How well the ``rgbd`` point map recovers a moving camera: its poses against the synthetic clips' true ones.

    python bench/camera_motion.py data/masks/selection data/masks/selection_diverse

Each corpus runs decode (frames scaled to 640 pixels across), hands (``--hands``), mask (``--mask``) and
the ``rgbd`` pointmap (always recomputed) in a store under ``runs/camera_motion/``. Per clip: whether
the clip was solved, and the largest rotation (degrees) and translation (centimetres) error of
``T_cam0_cam`` over the clip, against what taking the camera as still costs (the camera's own motion);
for a still camera, the motion it was given instead; seconds per frame of the pointmap stage. Writes
``--out`` (JSON) and prints a table. The synthetic clips at 640x480 come from ``compose synth --size
640x480`` (``bench/mask_quality.py`` uses the same corpora).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np
from recompute import run_recomputing
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]


def run_pointmap(corpus: Path, store: Path, hands: str, mask: str) -> float:
    """decode, hands, mask and the ``rgbd`` pointmap (recomputed) on ``corpus``; the pointmap's seconds."""
    stages = {
        "decode": {"long_side": 640},
        "hands": {"backend": {"name": hands}},
        "mask": {"backend": {"name": mask}},
        "pointmap": {"backend": {"name": "rgbd"}},
    }
    return run_recomputing(corpus, store, stages, "pointmap")


def clip_errors(config: Path) -> list[dict]:
    from pipeline.config import load_config
    from pipeline.plan import Plan
    from stages.decode import FRAMES, VIDEO, read_frames
    from stages.pointmap import POINTS, read_points
    from workers.datasets.gt_corpus import GroundTruth

    plan = Plan(load_config(str(config)))
    rows = []
    for video in plan.videos:
        reader = plan.finished_inputs(video, (FRAMES, VIDEO, POINTS), "bench/camera_motion")
        if reader is None or video.gt_uri is None:
            continue
        frames = read_frames(reader)
        track = read_points(reader)
        poses = GroundTruth(video.gt_uri, video.video_id).camera_poses_at(frames.source_frame_index)
        if poses is None:
            continue
        world_cam = Rotation.from_quat(poses[0])
        true_r = world_cam[0].inv() * world_cam
        true_t = world_cam[0].inv().apply(poses[1] - poses[1][0])
        still_deg = float(np.degrees(true_r.magnitude()).max())
        still_cm = float(100 * np.linalg.norm(true_t, axis=1).max())
        solved = bool(track.cam_pose_valid.all())
        estimated_r = Rotation.from_quat(track.cam_quat_xyzw)
        rows.append(
            {
                "video": video.video_id,
                "frames": len(frames),
                "moving": still_cm >= 0.5 or still_deg >= 0.5,
                "solved": solved,
                "rotation_deg": float(np.degrees((true_r.inv() * estimated_r).magnitude()).max()),
                "translation_cm": float(100 * np.linalg.norm(true_t - track.cam_t_xyz_m, axis=1).max()),
                "still_rotation_deg": still_deg,
                "still_translation_cm": still_cm,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("corpora", nargs="+", type=Path)
    parser.add_argument("--hands", default="synthetic", help="the hands backend")
    parser.add_argument("--mask", default="rgbd", help="the mask backend")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "camera_motion" / "camera_motion.json")
    args = parser.parse_args()
    results = {}
    for corpus in args.corpora:
        store = ROOT / "runs" / "camera_motion" / corpus.name / f"{args.mask}_{args.hands}"
        seconds = run_pointmap(corpus.resolve(), store, args.hands, args.mask)
        rows = clip_errors(store / "run.yaml")
        frames = sum(r["frames"] for r in rows)
        results[corpus.name] = {"rows": rows, "seconds_per_frame": seconds / max(1, frames)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1))
    for name, result in results.items():
        rows = [r for r in result["rows"] if r["moving"]]
        still = [r for r in result["rows"] if not r["moving"]]
        print(f"\n{name}: {result['seconds_per_frame'] * 1000:.0f} ms/frame; {len(rows)} clips with a moving camera")
        for r in rows:
            print(
                f"  {r['video']}: {'solved' if r['solved'] else 'unsolved (taken as still)'}; largest error "
                f"{r['rotation_deg']:.2f} deg, {r['translation_cm']:.2f} cm (still camera: "
                f"{r['still_rotation_deg']:.2f} deg, {r['still_translation_cm']:.2f} cm)"
            )
        solved = [r for r in rows if r["solved"]]
        if solved:
            print(
                f"  solved {len(solved)} of {len(rows)}: median largest error "
                f"{statistics.median(r['rotation_deg'] for r in solved):.2f} deg, "
                f"{statistics.median(r['translation_cm'] for r in solved):.2f} cm"
            )
        if still:
            turn = max(r["rotation_deg"] for r in still)
            shift = max(r["translation_cm"] for r in still)
            print(
                f"  {len(still)} clips with a still camera, {sum(r['solved'] for r in still)} solved: largest "
                f"motion given {turn:.2f} deg, {shift:.2f} cm"
            )


if __name__ == "__main__":
    main()
