"""Choosing the executor a run uses: Ray when an address is given or the config asks for it, else in-process."""

from __future__ import annotations

from typing import Any

from pipeline.config import LoadedConfig
from pipeline.executor import Executor, InProcessExecutor


def make_executor(config: LoadedConfig, address: str | None = None, **options: Any) -> Executor:
    """``address`` "local" starts a local Ray instance, "auto" joins this machine's cluster, ``ray://...``
    connects a client; None follows ``executor.kind`` of the config. ``options`` go to the executor
    (``force``, ``only``, ``progress``)."""
    if address is not None or config.run.executor.kind == "ray":
        from pipeline.ray_executor import RayExecutor

        return RayExecutor(config, address=None if address == "local" else address, **options)
    return InProcessExecutor(config, **options)
