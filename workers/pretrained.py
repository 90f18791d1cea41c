"""Pretrained weights for backends: loading a transformers model with the error users need, and a cheap
identity of the weights for the cache key."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from pipeline.stage import StageError
from workers.backends import BackendParams
from workers.devices import DeviceParams, torch_device


def weights_identity(name: str) -> Any:
    """What identifies weights named by a local file or folder (the size and modification time of each
    file) or by a hub id (the id itself: the hub's revision is not pinned here). Never reads the weights."""
    path = os.path.expanduser(name)
    if os.path.isfile(path):
        stat = os.stat(path)
        return {"size": stat.st_size, "mtime_ns": stat.st_mtime_ns}
    if os.path.isdir(path):
        return {entry: weights_identity(os.path.join(path, entry)) for entry in sorted(os.listdir(path))}
    return name


@contextmanager
def quiet_weights_loading() -> Iterator[None]:
    """transformers' progress bars off while weights load, as they were after: it draws one on stderr for
    every checkpoint, terminal or not, and a run has its own progress (with ``--no-progress`` or in a log,
    one line per video)."""
    from transformers.utils import logging as transformers_logging

    enabled = transformers_logging.is_progress_bar_enabled()
    transformers_logging.disable_progress_bar()
    try:
        yield
    finally:
        if enabled:
            transformers_logging.enable_progress_bar()


def names_a_path(name: str) -> bool:
    """Whether ``name`` can only be a local path: absolute, ``~``, ``./`` or ``../``, or with more than one
    ``/`` (a hub id is ``repo`` or ``namespace/repo``)."""
    return os.path.isabs(name) or name.startswith((".", "~")) or name.count("/") > 1


def load_pretrained(model_class: str, processor_class: str, name: str, what: str, config_key: str, device: str):
    """(model on ``device`` in eval mode, processor) for a local directory or hub id ``name``; the classes are
    named in transformers' namespace.

    A missing one fails the video with ``no_checkpoint``, naming ``config_key`` and what to put there; a
    path that does not exist fails before transformers is imported (that import alone takes seconds).
    """
    fix = (
        f"set {config_key} to a local directory saved with save_pretrained, "
        "or to a hub id on a machine that can reach the hub"
    )
    if names_a_path(name) and not os.path.exists(os.path.expanduser(name)):
        raise StageError("no_checkpoint", f"cannot load {what} {name!r}: no such file or directory; {fix}")
    import transformers

    try:
        with quiet_weights_loading():
            processor = getattr(transformers, processor_class).from_pretrained(name)
            model = getattr(transformers, model_class).from_pretrained(name).to(device).eval()
    except (
        OSError,
        ValueError,
    ) as exc:  # a missing directory is an OSError, or a ValueError when it is not a valid hub id either
        raise StageError("no_checkpoint", f"cannot load {what} {name!r} ({exc}); {fix}") from exc
    return model, processor


class PretrainedParams(DeviceParams, BackendParams):
    """Params of a backend that runs a transformers checkpoint named by ``model`` (a local directory or a
    hub id) on ``device``; the checkpoint's files (sizes and times) go into the cache key."""

    model: str

    def identity(self) -> dict[str, Any]:
        return {"model": weights_identity(self.model)}


def load_backend_model(
    params: PretrainedParams, model_class: str, processor_class: str, what: str, config_key: str
) -> tuple[str, Any, Any]:
    """(torch device, model, processor) of a ``PretrainedParams`` backend, loaded once per worker; the
    classes are named in transformers' namespace (``"Sam2VideoModel"``)."""
    device = torch_device(params.device)
    model, processor = load_pretrained(model_class, processor_class, params.model, what, config_key, device)
    return device, model, processor
