"""Frames per second of synthetic-corpus generation at 640x480 on this machine.

Measures, in one run: MuJoCo rendering alone (RGB, depth, labels and the hand-free
segmentation pass), the full generation (rendering plus H.264 encoding, PNG depth and masks,
Parquet ground truth) in this process, and the same with ``--workers`` processes (the bytes are
compared). Prints a Markdown table and writes ``bench/results/synth_generation.json``.

    .venv/bin/python bench/synth_generation.py [--videos 2] [--frames 48] [--size 640x480] [--workers 2]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path

from workers.synth import SynthSpec, usable_cpus, write_corpus
from workers.synth.render import render_clip


def digests(root: str) -> dict[str, str]:
    """Every file under ``root`` (relative path) with the SHA-256 of its bytes."""
    return {
        str(path.relative_to(root)): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in Path(root).rglob("*")
        if path.is_file()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=2)
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--workers", type=int, default=usable_cpus())
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    spec = SynthSpec(videos=args.videos, seed=0, frames=args.frames, width=width, height=height)
    frames = args.videos * args.frames

    started = time.perf_counter()
    for index in range(args.videos):
        for _ in render_clip(spec.clip(index)).frames:
            pass
    render_s = time.perf_counter() - started

    with tempfile.TemporaryDirectory() as out, tempfile.TemporaryDirectory() as parallel:
        started = time.perf_counter()
        write_corpus(out, spec)
        total_s = time.perf_counter() - started
        started = time.perf_counter()
        write_corpus(parallel, spec, workers=args.workers)
        parallel_s = time.perf_counter() - started
        same = digests(out) == digests(parallel)

    results = {
        "size": args.size,
        "videos": args.videos,
        "frames_per_video": args.frames,
        "render_fps": frames / render_s,
        "generation_fps": frames / total_s,
        "render_share": render_s / total_s,
        "workers": args.workers,
        "parallel_generation_fps": frames / parallel_s,
        "parallel_same_bytes": same,
    }
    os.makedirs(os.path.join(os.path.dirname(__file__), "results"), exist_ok=True)
    with open(os.path.join(os.path.dirname(__file__), "results", "synth_generation.json"), "w") as f:
        json.dump(results, f, indent=2)
    print(f"| {args.size}, {frames} frames | frames/s |\n|---|---|")
    print(f"| render only (4 passes a frame) | {results['render_fps']:.1f} |")
    print(f"| full generation (render + encode + ground truth) | {results['generation_fps']:.1f} |")
    print(f"| rendering's share of generation | {100 * results['render_share']:.0f}% |")
    parallel_row = f"full generation, {args.workers} processes (same bytes: {same})"
    print(f"| {parallel_row} | {results['parallel_generation_fps']:.1f} |")


if __name__ == "__main__":
    main()
