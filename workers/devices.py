"""The torch device a backend runs on."""

from __future__ import annotations


def torch_device(name: str) -> str:
    """``auto`` is CUDA when a GPU is visible, else the CPU; any other name is used as it is."""
    if name != "auto":
        return name
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


class DeviceResources:
    """Mixed into the params of backends with a ``device`` field: their worker asks for one GPU when
    ``device`` is ``cuda``. (``auto`` asks for none: on Ray, give the stage a GPU with
    ``executor.stages.<stage>.num_gpus`` and ``auto`` then finds it.)"""

    def resources(self):
        from pipeline.stage import Resources

        return Resources(num_cpus=1.0, num_gpus=1.0 if self.device == "cuda" else 0.0)
