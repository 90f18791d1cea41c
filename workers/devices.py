"""The torch device a backend runs on."""

from __future__ import annotations


def torch_device(name: str) -> str:
    """``auto`` is CUDA when a GPU is visible, else the CPU; any other name is used as it is."""
    if name != "auto":
        return name
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"
