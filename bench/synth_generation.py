"""Frames per second of synthetic-corpus generation at 640x480 on this machine.

Measures, in one run: MuJoCo rendering alone (RGB, depth, labels and the hand-free
segmentation pass), and the full generation (rendering plus H.264 encoding, PNG depth and masks,
Parquet ground truth). Prints a Markdown table and writes ``bench/results/synth_generation.json``.

    .venv/bin/python bench/synth_generation.py [--videos 2] [--frames 48] [--size 640x480]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from workers.synth import SynthSpec, write_corpus
from workers.synth.render import render_clip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=2)
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    spec = SynthSpec(videos=args.videos, seed=0, frames=args.frames, width=width, height=height)
    frames = args.videos * args.frames

    started = time.perf_counter()
    for index in range(args.videos):
        for _ in render_clip(spec.clip(index)).frames:
            pass
    render_s = time.perf_counter() - started

    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        write_corpus(out, spec)
        total_s = time.perf_counter() - started

    results = {
        "size": args.size,
        "videos": args.videos,
        "frames_per_video": args.frames,
        "render_fps": frames / render_s,
        "generation_fps": frames / total_s,
        "render_share": render_s / total_s,
    }
    os.makedirs(os.path.join(os.path.dirname(__file__), "results"), exist_ok=True)
    with open(os.path.join(os.path.dirname(__file__), "results", "synth_generation.json"), "w") as f:
        json.dump(results, f, indent=2)
    print(f"| {args.size}, {frames} frames | frames/s |\n|---|---|")
    print(f"| render only (4 passes a frame) | {results['render_fps']:.1f} |")
    print(f"| full generation (render + encode + ground truth) | {results['generation_fps']:.1f} |")
    print(f"| rendering's share of generation | {100 * results['render_share']:.0f}% |")


if __name__ == "__main__":
    main()
