"""The ``paper`` preset's training step with per-frame DINOv2 features cached, against encoding every
window's frames (the baseline), in the same run.

A ViT-S/14 of DINOv2's architecture (randomly initialised: the weights cannot be had here; the cost is
the architecture's), 224-pixel crops, three-frame windows: the time of one optimiser step (forward and
backward through the heads) when each window's three frames go through DINOv2, and when their features
come from the cache that ``compose train`` fills once per frame (``cache_frame_features``); and the
one-time cost of filling it, per frame. Prints a Markdown table and writes
``bench/results/paper_training_step.json``.

    .venv/bin/python bench/paper_training_step.py [--batch 8] [--steps 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=8, help="windows per step")
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    from transformers import Dinov2Config, Dinov2Model

    from workers.compose.losses import PAIRS_ABC
    from workers.compose.network import ComPoseConfig, ComPoseNet

    with tempfile.TemporaryDirectory() as tmp:
        vit_s14 = Dinov2Config(
            hidden_size=384, num_hidden_layers=12, num_attention_heads=6, intermediate_size=1536, patch_size=14
        )
        Dinov2Model(vit_s14).save_pretrained(tmp)
        config = ComPoseConfig.preset_config("paper", backbone_id=tmp)
        model = ComPoseNet(config)
    trainable = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=1e-4)
    b, n, s = args.batch, 3, config.crop_size
    batch = {
        "images": torch.randint(0, 256, (b, n, s, s, 3), dtype=torch.uint8),
        "masks": (torch.rand(b, n, s, s) > 0.5).float(),
        "offsets": torch.tensor([[0.0, 1.0, 2.0]]).expand(b, n),
        "joints_uv": torch.rand(b, n, 21, 2) * 2 - 1,
        "joints_cam": torch.rand(b, n, 21, 3, dtype=torch.float64) * 0.1 + torch.tensor([0.0, 0.0, 0.5]).double(),
        "centroid": torch.rand(b, n, 3, dtype=torch.float64) * 0.1 + torch.tensor([0.0, 0.0, 0.5]).double(),
        "scene": torch.randn(b, n, config.cloud_points + 21, 5),
    }

    began = time.perf_counter()
    with torch.no_grad():
        features = model.backbone_features(batch["images"].reshape(-1, s, s, 3)).half()
    encode_s = (time.perf_counter() - began) / (b * n)
    features = features.reshape(b, n, config.tokens_per_frame, config.dim)

    def step(**extra) -> float:
        began = time.perf_counter()
        weights, alpha, delta = model(**batch, pairs=PAIRS_ABC, **extra)
        loss = weights.square().mean() + alpha.mean() + delta.square().mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        return time.perf_counter() - began

    step()  # warm-up
    encoding = min(step() for _ in range(args.steps))
    cached = min(step(features=features) for _ in range(args.steps))
    result = {
        "batch_windows": b,
        "threads": args.threads,
        "step_encoding_frames_s": encoding,
        "step_cached_features_s": cached,
        "speedup": encoding / cached,
        "cache_fill_per_frame_s": encode_s,
        "cache_bytes_per_frame": config.tokens_per_frame * config.dim * 2,
    }
    print("| step (batch of windows) | seconds |\n| --- | ---: |")
    print(f"| every window's frames through DINOv2 | {encoding:.3f} |")
    print(f"| frames' features from the cache | {cached:.3f} ({encoding / cached:.1f}x faster) |")
    print(f"| filling the cache, per frame, once | {encode_s:.3f} |")
    os.makedirs("bench/results", exist_ok=True)
    with open("bench/results/paper_training_step.json", "w") as f:
        json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
