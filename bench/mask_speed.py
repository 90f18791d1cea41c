"""What the weight-free masks cost per frame at 1280x720 on one core: ``rgbd`` against ``classical``.

    python bench/mask_speed.py [--frames 24]

Renders one synthetic 1280x720 clip (cached under ``bench/results/corpora``), runs decode and the
``synthetic`` hands once, then each mask backend (``rgbd`` also without ``still_parts``, the camera's
motion and the still-part test) with every library held to one thread, and prints seconds per frame of
the mask stage (the stage's own timer) and the ratios.
"""

from __future__ import annotations

import argparse
import os

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[variable] = "1"

from pathlib import Path  # noqa: E402

HERE = Path(__file__).resolve().parent


def main() -> None:
    import cv2
    from mask_quality import run_masks

    from workers.synth import SynthSpec, write_corpus

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=24)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    corpus = HERE / "results" / "corpora" / f"1280x720_f{args.frames}_n1"
    if not (corpus / "manifest.csv").exists():
        write_corpus(str(corpus), SynthSpec(videos=1, seed=7, frames=args.frames, width=1280, height=720))
    seconds = {}
    variants = {"rgbd": ("rgbd", {}), "rgbd_no_still": ("rgbd", {"still_parts": False}), "classical": ("classical", {})}
    for name, (backend, params) in variants.items():
        store = HERE / "results" / "mask_speed" / name
        seconds[name] = run_masks(corpus, backend, store, long_side=1280, params=params) / args.frames
        print(f"{name:14s} {seconds[name]:.3f} s a frame at 1280x720, one thread")
    print(f"rgbd / classical: {seconds['rgbd'] / seconds['classical']:.2f}")
    print(f"still_parts' share of rgbd: {1 - seconds['rgbd_no_still'] / seconds['rgbd']:.2f}")


if __name__ == "__main__":
    main()
