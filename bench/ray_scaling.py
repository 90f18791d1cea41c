"""Does Ray pay for itself: the same per-video work on a local Ray instance with 1 and with 2 CPUs.

A synthetic corpus (``--videos`` clips of ``--frames`` frames at 320x240) through decode, the synthetic
perception backends, ComPose and anchoring, where per-video work dominates; each run in a fresh process
on an empty store: in-process, then Ray with ``num_cpus`` 1 and 2. The speed-up is the 1-CPU run's time
over the 2-CPU run's (the engine's target: at least 1.8x).

    .venv/bin/python bench/ray_scaling.py [--videos 8] [--frames 48]

Writes ``bench/results/ray_scaling.json`` and prints the figures, with the CPU seconds each run's processes
used (sampled every half second): the stage workers, Ray's own processes (raylet, GCS, its helper actors)
and the driver. On a machine with as many cores as workers, the last two share the workers' cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import psutil
import yaml

HERE = Path(__file__).resolve().parent
SYNTHETIC = {"backend": {"name": "synthetic"}}
STAGES = {"decode": {}, "mask": SYNTHETIC, "pointmap": SYNTHETIC, "hands": SYNTHETIC, "compose": {}, "anchor": {}}


def timed_run(work: Path, name: str, manifest: Path, executor: dict) -> dict:
    config = work / f"{name}.yaml"
    config.write_text(
        yaml.safe_dump({"store": str(work / name), "corpus": str(manifest), "executor": executor, "stages": STAGES})
    )
    with tempfile.TemporaryFile("w+") as stdout, tempfile.TemporaryFile("w+") as stderr:
        child = subprocess.Popen(
            [sys.executable, str(HERE / "child_run.py"), str(config)], stdout=stdout, stderr=stderr, text=True
        )
        cpu_s = cpu_seconds_while(child)
        stdout.seek(0), stderr.seek(0)
        if child.returncode != 0:
            raise SystemExit(f"{name} failed:\n{stderr.read()[-3000:]}")
        result = json.loads(stdout.read().strip().splitlines()[-1])
    result["cpu_s"] = cpu_s
    failed = {s: c["failed"] for s, c in result["stages"].items() if c["failed"]}
    if failed:
        raise SystemExit(f"{name}: failures {failed}")
    return result


def process_group(process: psutil.Process, driver_pid: int) -> str | None:
    """Which part of a run a process is: "workers" (Ray Data's stage workers), "ray" (Ray's own processes
    and helper actors), "driver" (the run's process), or None (not the run's)."""
    if process.pid == driver_pid:
        return "driver"
    name = process.name()
    if name.startswith("ray::MapWorker"):
        return "workers"
    if name.startswith("ray::") or name in ("raylet", "gcs_server") or "ray/" in " ".join(process.cmdline()[:2]):
        return "ray"
    return None


def cpu_seconds_while(child: subprocess.Popen, period_s: float = 0.5) -> dict[str, float]:
    """CPU seconds (user + system) that the run's processes used until ``child`` ended, by ``process_group``;
    processes that were running before it started count from then. A process's last half second before it
    ended is not seen."""
    before: dict[int, float] = {}
    for process in psutil.process_iter():
        try:
            times = process.cpu_times()
            before[process.pid] = times.user + times.system
        except psutil.Error:
            pass
    last: dict[int, tuple[str, float]] = {}
    while child.poll() is None:
        for process in psutil.process_iter():
            try:
                group = process_group(process, child.pid)
                if group is not None:
                    times = process.cpu_times()
                    last[process.pid] = (group, times.user + times.system - before.get(process.pid, 0.0))
            except psutil.Error:  # ended, or a zombie
                pass
        time.sleep(period_s)
    totals: dict[str, float] = defaultdict(float)
    for group, seconds in last.values():
        totals[group] += seconds
    return {group: round(totals[group], 2) for group in ("workers", "ray", "driver")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=8)
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "ray_scaling.json")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        subprocess.run(
            [
                str(Path(sys.executable).with_name("compose")),
                "synth",
                "--out",
                str(work / "corpus"),
                "--videos",
                str(args.videos),
                "--seed",
                "21",
                "--frames",
                str(args.frames),
                "--size",
                "320x240",
            ],
            check=True,
            capture_output=True,
        )
        manifest = work / "corpus" / "manifest.csv"
        runs = {
            "inprocess": timed_run(work, "inprocess", manifest, {}),
            "ray_1cpu": timed_run(work, "ray_1cpu", manifest, {"kind": "ray", "num_cpus": 1}),
            "ray_2cpu": timed_run(work, "ray_2cpu", manifest, {"kind": "ray", "num_cpus": 2}),
        }
    result = {
        "videos": args.videos,
        "frames": args.frames,
        "wall_s": {name: r["wall_s"] for name, r in runs.items()},
        "stage_s": {name: {s: c["seconds"] for s, c in r["stages"].items()} for name, r in runs.items()},
        "cpu_s": {name: r["cpu_s"] for name, r in runs.items()},
        "speedup_2_over_1_cpu": runs["ray_1cpu"]["wall_s"] / runs["ray_2cpu"]["wall_s"],
        "ray_2cpu_over_inprocess": runs["ray_2cpu"]["wall_s"] / runs["inprocess"]["wall_s"],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(
        f"{args.videos} videos x {args.frames} frames (decode, synthetic perception, compose, anchor): "
        + ", ".join(f"{name} {s:.1f} s" for name, s in result["wall_s"].items())
        + f"; Ray 2 CPUs over 1: {result['speedup_2_over_1_cpu']:.2f}x; seconds inside the stages, summed over "
        + "videos: "
        + ", ".join(f"{name} {sum(stages.values()):.1f} s" for name, stages in result["stage_s"].items())
        + "; CPU seconds (stage workers / Ray's own processes / driver): "
        + ", ".join(
            f"{name} {c['workers']:.1f} / {c['ray']:.1f} / {c['driver']:.1f}" for name, c in result["cpu_s"].items()
        )
    )


if __name__ == "__main__":
    main()
