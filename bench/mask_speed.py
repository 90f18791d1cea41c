"""What the weight-free masks cost per frame at 1280x720 on one core: ``rgbd`` against ``classical``.

    python bench/mask_speed.py [--frames 24]

Renders one synthetic 1280x720 clip (cached under ``bench/results/corpora``), runs decode and the
``synthetic`` hands once, then each mask backend (``rgbd`` also without ``still_parts``, the camera's
motion and the still-part test, and without ``rim_share``, the hand's rim test) with every library held
to one thread, and prints seconds per frame of the mask stage (the stage's own timer) and the ratios.
Each backend first segments a 2-frame clip untimed, so the imports and first calls of the process are
not charged to whichever backend runs first; then ``--rounds`` rounds run every backend in turn, and the
median round is reported with the range (single runs on this shared machine spread by up to 1.5x).
"""

from __future__ import annotations

import argparse
import os
import statistics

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
    parser.add_argument("--rounds", type=int, default=3, help="timed rounds of every backend (default 3)")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    corpora = HERE / "results" / "corpora"
    warmup, corpus = corpora / "1280x720_f2_n1", corpora / f"1280x720_f{args.frames}_n1"
    for path, frames in ((warmup, 2), (corpus, args.frames)):
        if not (path / "manifest.csv").exists():
            write_corpus(str(path), SynthSpec(videos=1, seed=7, frames=frames, width=1280, height=720))
    variants = {
        "rgbd": ("rgbd", {}),
        "rgbd_no_still": ("rgbd", {"still_parts": False}),
        "rgbd_no_rim": ("rgbd", {"rim_share": 0.0}),
        "classical": ("classical", {}),
    }
    rounds: dict[str, list[float]] = {name: [] for name in variants}
    for name, (backend, params) in variants.items():
        run_masks(warmup, backend, HERE / "results" / "mask_speed" / "warmup" / name, long_side=1280, params=params)
    for _ in range(args.rounds):
        for name, (backend, params) in variants.items():
            store = HERE / "results" / "mask_speed" / name
            rounds[name].append(run_masks(corpus, backend, store, long_side=1280, params=params) / args.frames)
    seconds = {name: statistics.median(values) for name, values in rounds.items()}
    for name, values in rounds.items():
        print(
            f"{name:14s} {seconds[name]:.3f} s a frame at 1280x720, one thread "
            f"(median of {len(values)} rounds, {min(values):.3f}-{max(values):.3f})"
        )
    print(f"rgbd / classical: {seconds['rgbd'] / seconds['classical']:.2f}")
    print(f"still_parts' share of rgbd: {1 - seconds['rgbd_no_still'] / seconds['rgbd']:.2f}")
    print(f"rim_share's share of rgbd: {1 - seconds['rgbd_no_rim'] / seconds['rgbd']:.2f}")


if __name__ == "__main__":
    main()
