"""The project's benchmark: where the time goes, how cost grows, and how close we are to the floor.

Every figure that matters is a ratio of two runs made here, in the same invocation, on the same
synthetic corpus (320x240 clips through the whole per-video chain: decode, the synthetic perception
backends, ComPose with the shipped checkpoint, anchoring and the robot checks; ``compose_inference.py``
and ``robot_checks.py`` take the last two apart), so a noisy machine shifts both sides:

- per stage: frames per second, seconds per video, peak resident memory (each stage in a fresh process);
- the floor: PyAV decode of every frame the pipeline uses; end-to-end time over the floor, per executor;
- bookkeeping: run time not spent inside stages (engine, store, caching), as a share of the run;
- cache: a fully cached rerun over the first run, and re-running pointmap over the first run;
- growth: time and peak memory for 1, 4, 16 videos of 60 frames and for 60, 150, 300 frames per video;
- kernels: ICP per frame pair at 1k / 5k / 20k points, batched weighted Procrustes per frame;
- Ray scaling: the same corpus on 1 and 2 CPUs.

    .venv/bin/python bench/run.py [--quick]

Writes ``bench/results/bench.json`` and ``bench/results/bench.md`` and prints the Markdown.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
SYNTHETIC = {"backend": {"name": "synthetic"}}
STAGES = {
    "decode": {},
    "mask": SYNTHETIC,
    "pointmap": SYNTHETIC,
    "hands": SYNTHETIC,
    "catalog": {},
    "compose": {},
    "anchor": {},
    "feasibility": {},
}
VIDEO_STAGES = ["decode", "hands", "mask", "pointmap", "compose", "anchor", "feasibility"]
SIZE = (320, 240)


def base_clips(frames: int, count: int) -> Path:
    """A generated corpus of ``count`` clips of ``frames`` frames, cached between benchmark runs."""
    from workers.synth import SynthSpec, write_corpus

    folder = RESULTS / "corpora" / f"{SIZE[0]}x{SIZE[1]}_f{frames}_n{count}"
    if not (folder / "manifest.csv").exists():
        write_corpus(str(folder), SynthSpec(videos=count, seed=7, frames=frames, width=SIZE[0], height=SIZE[1]))
    return folder


def corpus(videos: int, frames: int, work: Path) -> Path:
    """``videos`` videos made by copying a few generated clips (and their ground truth) under new ids."""
    base = base_clips(frames, min(videos, 2))
    with open(base / "manifest.csv") as f:
        rows = list(csv.DictReader(f))
    folder = work / f"corpus_v{videos}_f{frames}"
    if folder.exists():
        shutil.rmtree(folder)
    (folder / "videos").mkdir(parents=True)
    out_rows = []
    for i in range(videos):
        row = dict(rows[i % len(rows)])
        source_id, video_id = row["video_id"], f"v{i:03d}_f{frames}"
        shutil.copy(base / row["uri"], folder / "videos" / f"{video_id}.mp4")
        shutil.copytree(base / "gt" / source_id, folder / "gt" / video_id)
        row.update(
            uri=f"videos/{video_id}.mp4",
            video_id=video_id,
            depth_uri=f"gt/{video_id}/depth.parquet",
            gt_uri=f"gt/{video_id}",
        )
        out_rows.append(row)
    with open(folder / "manifest.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(out_rows[0]))
        writer.writeheader()
        writer.writerows(out_rows)
    return folder / "manifest.csv"


def config(manifest: Path, store: Path, executor: dict | None = None) -> Path:
    path = store.parent / f"{store.name}.yaml"
    data = {
        "store": str(store),
        "corpus": str(manifest),
        "stages": STAGES,
        "executor": executor or {"kind": "inprocess"},
    }
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def child(config_path: Path, *args: str) -> dict:
    """Run the pipeline in a fresh process (so its peak memory is its own) and return its figures."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    result = subprocess.run(
        [sys.executable, str(HERE / "child_run.py"), str(config_path), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
    )
    if result.returncode != 0:
        raise RuntimeError(f"benchmark run failed:\n{result.stdout}\n{result.stderr}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def decode_floor(manifest: Path) -> float:
    """Seconds to decode every frame of every video with PyAV, to RGB: the cost no pipeline avoids."""
    import av

    with open(manifest) as f:
        uris = [manifest.parent / row["uri"] for row in csv.DictReader(f)]
    started = time.perf_counter()
    for uri in uris:
        with av.open(str(uri)) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            for frame in container.decode(stream):
                frame.to_ndarray(format="rgb24")
    return time.perf_counter() - started


def stage_seconds(run: dict) -> float:
    return sum(s["seconds"] for s in run["stages"].values())


def kernels(quick: bool) -> dict:
    import torch
    from scipy.spatial.transform import Rotation

    from workers.geometry.icp import ICPParams, icp_relative_rotation
    from workers.geometry.procrustes import weighted_procrustes

    rng = np.random.default_rng(0)
    out: dict = {"icp_ms": {}}
    rotation = Rotation.from_euler("xyz", [4, -3, 5], degrees=True).as_matrix()
    for n in (1000, 5000, 20000):
        size = np.array([0.08, 0.05, 0.15])
        points = rng.uniform(-0.5, 0.5, size=(n, 3)) * size
        face = rng.integers(0, 3, size=n)
        points[np.arange(n), face] = np.sign(rng.uniform(-1, 1, size=n)) * size[face] / 2
        target = points @ rotation.T + rng.normal(scale=0.001, size=points.shape)
        times = []
        for _ in range(3 if quick else 5):
            started = time.perf_counter()
            icp_relative_rotation(points, target, ICPParams(voxel_ratio=0.0))
            times.append(time.perf_counter() - started)
        out["icp_ms"][str(n)] = 1000 * statistics.median(times)
    frames = 2000
    joints_i = torch.tensor(rng.normal(scale=0.04, size=(frames, 21, 3)))
    joints_j = joints_i + 0.001 * torch.randn_like(joints_i)
    weights = torch.rand(frames, 21, dtype=torch.float64)
    weighted_procrustes(joints_i[:10], joints_j[:10], weights[:10])
    started = time.perf_counter()
    weighted_procrustes(joints_i, joints_j, weights)
    out["procrustes_us_per_frame"] = 1e6 * (time.perf_counter() - started) / frames
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description="compose-pipeline benchmark")
    parser.add_argument("--quick", action="store_true", help="smaller growth sweep (1, 4 videos; 60, 150 frames)")
    args = parser.parse_args()
    work = RESULTS / "work"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    report: dict = {"size": f"{SIZE[0]}x{SIZE[1]}", "cpus": os.cpu_count()}

    manifest = corpus(4, 60, work)
    report["floor_s"] = decode_floor(manifest)
    first = child(config(manifest, work / "inprocess"))
    report["inprocess_first"] = first
    report["per_stage"] = {}
    staged = config(manifest, work / "staged")
    for name in VIDEO_STAGES:
        run = child(staged, "--stage", name)
        s = first["stages"][name]
        report["per_stage"][name] = {
            "frames_per_s": s["frames"] / s["seconds"] if s["seconds"] else None,
            "s_per_video": s["seconds"] / max(1, s["done"]),
            "peak_rss_mb": run["peak_rss_mb"],
        }
    cached = child(config(manifest, work / "inprocess"))
    late = child(config(manifest, work / "inprocess"), "--stage", "pointmap", "--force")
    report["cache"] = {
        "cached_over_first": cached["run_s"] / first["run_s"],
        "late_stage_over_first": late["run_s"] / first["run_s"],
    }
    ray_first = child(config(manifest, work / "ray2", {"kind": "ray", "num_cpus": 2}), "--ray")
    ray_one = child(config(manifest, work / "ray1", {"kind": "ray", "num_cpus": 1}), "--ray")
    report["executors"] = {
        "inprocess": {
            "run_s": first["run_s"],
            "over_floor": first["run_s"] / report["floor_s"],
            "bookkeeping_share": 1 - stage_seconds(first) / first["run_s"],
        },
        "ray": {
            "run_s": ray_first["run_s"],
            "over_floor": ray_first["run_s"] / report["floor_s"],
            "bookkeeping_share": 1 - stage_seconds(ray_first) / ray_first["run_s"],
            "speedup_2_over_1_cpu": ray_one["run_s"] / ray_first["run_s"],
        },
    }
    growth = {}
    for videos, frames_per in ([(1, 60), (4, 60)] if args.quick else [(1, 60), (4, 60), (16, 60)]) + (
        [(1, 150)] if args.quick else [(1, 150), (1, 300)]
    ):
        m = corpus(videos, frames_per, work)
        run = child(config(m, work / f"growth_v{videos}_f{frames_per}"))
        growth[f"{videos}x{frames_per}"] = {
            "videos": videos,
            "frames": frames_per,
            "run_s": run["run_s"],
            "s_per_frame": run["run_s"] / (videos * frames_per),
            "peak_rss_mb": run["peak_rss_mb"],
        }
    report["growth"] = growth
    report["kernels"] = kernels(args.quick)
    report["targets"] = targets(report)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "bench.json").write_text(json.dumps(report, indent=2))
    markdown = render(report)
    (RESULTS / "bench.md").write_text(markdown)
    print(markdown)
    shutil.rmtree(work)


def targets(report: dict) -> dict:
    out = {
        "bookkeeping_under_10pct_inprocess": report["executors"]["inprocess"]["bookkeeping_share"] < 0.10,
        "cached_rerun_under_2pct": report["cache"]["cached_over_first"] < 0.02,
    }
    growth = report["growth"]
    if "16x60" in growth:
        out["memory_flat_4_to_16_videos_within_10pct"] = (
            growth["16x60"]["peak_rss_mb"] <= 1.10 * growth["4x60"]["peak_rss_mb"]
        )
    return out


def render(r: dict) -> str:
    lines = [
        f"## compose-pipeline benchmark ({r['size']} synthetic clips, synthetic backends, {r['cpus']} CPUs)",
        "",
        "| stage | frames/s | s/video | peak RSS (MB, own process) |",
        "|---|---|---|---|",
    ]
    for name, s in r["per_stage"].items():
        lines.append(f"| {name} | {s['frames_per_s']:.0f} | {s['s_per_video']:.3f} | {s['peak_rss_mb']:.0f} |")
    e = r["executors"]
    lines += [
        "",
        "| executor | run (s) | over decode floor | bookkeeping share |",
        "|---|---|---|---|",
        f"| decode floor (PyAV) | {r['floor_s']:.2f} | 1.00 | - |",
    ]
    for name in ("inprocess", "ray"):
        lines.append(
            f"| {name} | {e[name]['run_s']:.2f} | {e[name]['over_floor']:.2f} "
            f"| {100 * e[name]['bookkeeping_share']:.1f}% |"
        )
    lines += [
        "",
        f"Ray on 2 CPUs vs 1: speed-up {e['ray']['speedup_2_over_1_cpu']:.2f}x.",
        "",
        f"Cache: fully cached rerun = {100 * r['cache']['cached_over_first']:.2f}% of the first run; "
        f"re-running pointmap = {100 * r['cache']['late_stage_over_first']:.1f}% of it.",
        "",
        "| growth (videos x frames) | run (s) | s per frame | peak RSS (MB) |",
        "|---|---|---|---|",
    ]
    for key, g in r["growth"].items():
        lines.append(f"| {key} | {g['run_s']:.2f} | {1000 * g['s_per_frame']:.2f} ms | {g['peak_rss_mb']:.0f} |")
    k = r["kernels"]
    lines += ["", "| kernel | cost |", "|---|---|"]
    for n, ms in k["icp_ms"].items():
        lines.append(f"| ICP, {int(n) // 1000}k points, point-to-point | {ms:.1f} ms per frame pair |")
    lines.append(f"| weighted Procrustes, batched | {k['procrustes_us_per_frame']:.1f} us per frame |")
    lines.append("| compose network and its parts | `bench/compose_inference.py` |")
    lines.append("| kinematic check, retiming, OSC replay | `bench/robot_checks.py` |")
    lines += ["", "| target | met |", "|---|---|"] + [
        f"| {name} | {'yes' if ok else 'NO'} |" for name, ok in r["targets"].items()
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
