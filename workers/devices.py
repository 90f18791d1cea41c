"""The one device parameter of every torch-backed backend and stage, and the device it resolves to."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from pipeline.stage import Resources, StageParams

Device = Literal["cpu", "cuda", "auto"]
"""``auto`` is CUDA when a GPU is visible to the worker, else the CPU."""


def torch_device(name: str) -> str:
    """The torch device for a ``Device`` value (any other name is used as it is)."""
    if name != "auto":
        return name
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


class DeviceParams(StageParams):
    """Mixed into the params of backends that run a torch model: their worker asks Ray for one GPU when
    ``device`` is ``cuda``. (``auto`` asks for none: on Ray, give the stage a GPU with
    ``executor.stages.<stage>.num_gpus`` and ``auto`` then finds it.)"""

    device: Device = Field("auto", description="torch device: cpu, cuda, or auto (CUDA when the worker sees a GPU)")

    def resources(self) -> Resources | None:
        return Resources(num_cpus=1.0, num_gpus=1.0 if self.device == "cuda" else 0.0)
