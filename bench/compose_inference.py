"""ComPose inference cost per frame on CPU, against its geometric baseline in the same run.

On a synthetic clip run through the perception stages: the whole compose inference per frame (ICP of
consecutive frames, the evidence features, every frame encoded once, the heads over sliding windows,
Procrustes, SLERP, the rolling cue) against ICP alone (the object-only method's cost), with its parts, and the network
as it ran before each frame was encoded once (every frame encoded in each window holding it). Prints a
Markdown table and writes ``bench/results/compose_inference.json``.

    .venv/bin/python bench/compose_inference.py [--frames 96] [--threads 2] [--checkpoint DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np
import torch
import yaml


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=96)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--checkpoint", default=None, help="default: the shipped cpu checkpoint")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from pipeline.config import load_config
    from pipeline.executor import InProcessExecutor
    from pipeline.plan import Plan
    from stages.compose import NETWORK_INPUTS, read_video_inputs
    from workers.compose.checkpoint import SHIPPED_CPU_CHECKPOINT, load_model
    from workers.compose.evidence import frame_evidence, pair_evidence
    from workers.compose.inference import encode_video, predict_video, rolls_of, window_tensors
    from workers.compose.object_cue import ObjectCueParams, object_rotations
    from workers.geometry.rolling import RollingParams
    from workers.synth import SynthSpec, write_corpus

    with tempfile.TemporaryDirectory() as tmp:
        manifest = write_corpus(
            os.path.join(tmp, "corpus"), SynthSpec(videos=1, seed=11, frames=args.frames, width=320, height=240)
        )
        config = os.path.join(tmp, "run.yaml")
        with open(config, "w") as f:
            yaml.safe_dump(
                {
                    "store": os.path.join(tmp, "store"),
                    "corpus": manifest,
                    "stages": {
                        "decode": {},
                        **{n: {"backend": {"name": "synthetic"}} for n in ("mask", "pointmap", "hands")},
                    },
                },
                f,
            )
        loaded = load_config(config)
        InProcessExecutor(loaded, progress=False).run()
        plan = Plan(loaded)
        reader = plan.finished_inputs(plan.videos[0], NETWORK_INPUTS, "the benchmark")
        model = load_model(args.checkpoint or SHIPPED_CPU_CHECKPOINT, "--checkpoint")

        started = time.perf_counter()
        inputs = read_video_inputs(reader, model.config.crop_size)
        gather_s = time.perf_counter() - started
        count = len(inputs)
        frames = np.arange(count - 2)[:, None] + np.arange(3)[None, :]
        pairs = [(i, i + 1) for i in range(count - 1)]

        def best(fn) -> float:
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                fn()
                times.append(time.perf_counter() - t0)
            return min(times)

        def evidence():
            return pair_evidence(
                inputs,
                frame_evidence(inputs),
                pairs,
                object_rotations(inputs.points, pairs, ObjectCueParams(), grey=inputs.grey),
            )

        features = evidence() if model.config.evidence_features else None

        def network_per_window():
            """The network as it ran before encode-once: each frame encoded in each of the 3 windows holding it."""
            with torch.no_grad():
                for begin in range(0, len(frames), 32):
                    chunk = frames[begin : begin + 32]
                    extra = None if features is None else torch.from_numpy(features[chunk[:, :-1]])
                    model(**window_tensors(inputs, chunk), pairs=[(0, 1), (1, 2)], evidence=extra)

        def encode_once():
            with torch.no_grad():
                encode_video(model, inputs)

        def network_once():
            """The network as predict_video runs it: every frame encoded once, the heads per window."""
            with torch.no_grad():
                tokens = encode_video(model, inputs)
                for begin in range(0, len(frames), 32):
                    chunk = frames[begin : begin + 32]
                    extra = None if features is None else torch.from_numpy(features[chunk[:, :-1]])
                    model(
                        **window_tensors(inputs, chunk, pixels=False),
                        pairs=[(0, 1), (1, 2)],
                        evidence=extra,
                        frame_tokens=tokens[torch.from_numpy(chunk)],
                    )

        icp_s = best(lambda: object_rotations(inputs.points, pairs, ObjectCueParams(method="icp")))
        cue_s = best(lambda: object_rotations(inputs.points, pairs, ObjectCueParams(), grey=inputs.grey))
        evidence_s = best(evidence) if features is not None else 0.0
        encode_s = best(encode_once)
        per_window_s = best(network_per_window)
        once_s = best(network_once)
        rolling_s = best(lambda: rolls_of(inputs, pairs, RollingParams()))
        total_s = best(lambda: predict_video(model, inputs))
        unrolled_s = best(lambda: predict_video(model, inputs, rolling=RollingParams(enabled=False)))

    rows = {
        "input gathering (crops, masks, joints)": gather_s,
        "ICP of consecutive frames (the paper's object cue)": icp_s,
        "object cue of consecutive frames (flow, ICP where flow fails)": cue_s,
        "evidence features (includes its own object-cue pass)": evidence_s,
        "frame encoding, once per frame": encode_s,
        "network, each frame encoded once (encoding and heads)": once_s,
        "network with each frame encoded per window (before encode-once)": per_window_s,
        "rolling test (the body's turn information near resting frames, travel, axis)": rolling_s,
        "whole compose inference (object cue, evidence, encode once, heads, fusion, rolling cue)": total_s,
        "whole compose inference without the rolling cue": unrolled_s,
    }
    print(
        f"ComPose inference on CPU ({args.threads} threads), {count} frames at 320x240, preset {model.config.preset}\n"
    )
    print("| part | ms / frame |\n|---|---:|")
    for name, seconds in rows.items():
        print(f"| {name} | {1000 * seconds / count:.2f} |")
    print(
        f"\nencoding once makes the network {per_window_s / once_s:.2f}x faster; "
        f"compose costs {total_s / cue_s:.2f}x its object cue"
    )
    os.makedirs("bench/results", exist_ok=True)
    with open("bench/results/compose_inference.json", "w") as f:
        json.dump(
            {"frames": count, "threads": args.threads, "ms_per_frame": {k: 1000 * v / count for k, v in rows.items()}},
            f,
            indent=2,
        )


if __name__ == "__main__":
    main()
