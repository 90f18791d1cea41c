"""Tiny randomly initialised models of the real architectures, saved as their libraries save them."""

from __future__ import annotations

from pathlib import Path


def save_tiny_dinov2(path: Path) -> Path:
    """A one-layer DINOv2 of ViT-S/14's width and patch (what the ``paper`` preset expects), seeded,
    written with ``save_pretrained``."""
    import torch
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(0)
    config = Dinov2Config(
        hidden_size=384, num_hidden_layers=1, num_attention_heads=6, intermediate_size=96, patch_size=14, image_size=224
    )
    Dinov2Model(config).save_pretrained(path)
    return path
