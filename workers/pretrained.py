"""Loading a transformers model and its processor for a backend, with the error users need."""

from __future__ import annotations

from pipeline.stage import StageError


def load_pretrained(model_cls, processor_cls, name: str, what: str, config_key: str, device: str):
    """(model on ``device`` in eval mode, processor) for a local directory or hub id ``name``.

    A missing one fails the video with ``no_checkpoint``, naming ``config_key`` and what to put there.
    """
    try:
        processor = processor_cls.from_pretrained(name)
        model = model_cls.from_pretrained(name).to(device).eval()
    except (OSError, ValueError) as exc:  # a missing directory is an OSError, or a ValueError when it is not a valid hub id either
        raise StageError("no_checkpoint", f"cannot load {what} {name!r} ({exc}); set {config_key} to a local directory "
                                          "saved with save_pretrained, or to a hub id on a machine that can reach the hub") from exc
    return model, processor
