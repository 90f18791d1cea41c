"""ComPose checkpoints: a directory with ``model.safetensors`` (tensors only, never a pickle) and
``config.json`` (the architecture, and the training run that made it).

A checkpoint is named by a local directory (or its ``model.safetensors``) or, on machines that
can reach a model hub, by a hub id, which is downloaded with ``huggingface_hub``.
"""

from __future__ import annotations

import json
import os

from workers.compose import SHIPPED_CPU_CHECKPOINT
from workers.compose.network import ComPoseConfig, ComPoseNet

__all__ = ["SHIPPED_CPU_CHECKPOINT", "CheckpointError", "load_model", "resolve_checkpoint", "save_checkpoint"]
WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"


class CheckpointError(FileNotFoundError):
    pass


def save_checkpoint(
    directory: str, model: ComPoseNet, extra: dict | None = None, extra_files: dict | None = None
) -> None:
    """Write the checkpoint atomically: its files land in a temporary folder that is renamed into place.

    ``extra_files`` maps a file name to a function that writes that file at the path it is given.
    """
    from safetensors.torch import save_file

    from pipeline.publish import staging_dir, swap_into_place

    staging = staging_dir(directory)
    state = {k: v.detach().cpu().contiguous() for k, v in model.trainable_state_dict().items()}
    save_file(state, os.path.join(staging, WEIGHTS_FILE))
    with open(os.path.join(staging, CONFIG_FILE), "w") as f:
        json.dump({"model": model.config.model_dump(), **(extra or {})}, f, indent=2, sort_keys=True)
    for name, write in (extra_files or {}).items():
        write(os.path.join(staging, name))
    swap_into_place(staging, directory)


def resolve_checkpoint(name: str, config_key: str) -> str:
    """The local checkpoint directory for a path or hub id; a missing one names ``config_key``."""
    path = os.path.expanduser(name)
    if os.path.isfile(path) and path.endswith(".safetensors"):
        path = os.path.dirname(path)
    if os.path.isdir(path):
        if not os.path.isfile(os.path.join(path, WEIGHTS_FILE)):
            raise CheckpointError(
                f"{config_key}: {name!r} has no {WEIGHTS_FILE}; point it at a directory written by `compose train`"
            )
        return path
    looks_like_hub_id = name.count("/") == 1 and not name.startswith((".", "/", "~"))
    if looks_like_hub_id:
        try:
            from huggingface_hub import snapshot_download

            return snapshot_download(repo_id=name, allow_patterns=[WEIGHTS_FILE, CONFIG_FILE])
        except Exception as exc:
            raise CheckpointError(
                f"{config_key}: cannot fetch ComPose checkpoint {name!r} from the hub ({type(exc).__name__}: {exc}); "
                "set it to a local checkpoint directory (the shipped one is workers/compose/checkpoints/cpu)"
            ) from exc
    raise CheckpointError(
        f"{config_key}: ComPose checkpoint {name!r} does not exist; set it to a directory written by `compose train` "
        "(the shipped one is workers/compose/checkpoints/cpu) or to a hub id"
    )


def read_checkpoint_config(directory: str) -> dict:
    with open(os.path.join(directory, CONFIG_FILE)) as f:
        return json.load(f)


def trained_with_filled_turns(directory: str) -> bool:
    """Whether the checkpoint was trained on the object cue with its blind turns filled by the hand
    (``workers.compose.blind_turns``); checkpoints from before that option were not."""
    train = read_checkpoint_config(directory).get("train") or {}
    return bool((train.get("model") or {}).get("fill_blind_turns", False))


def trained_object_cue(directory: str) -> str:
    """The object-cue method (``ObjectCueParams.method``) the checkpoint was trained on; checkpoints from
    before the flow cue were trained on ICP's."""
    train = read_checkpoint_config(directory).get("train") or {}
    return str((train.get("object_cue") or {}).get("method", "icp"))


def load_model(name: str, config_key: str, device: str = "cpu", backbone_id: str | None = None) -> ComPoseNet:
    """Build the network a checkpoint describes and load its weights (strictly: every tensor must match)."""
    from safetensors.torch import load_file

    directory = resolve_checkpoint(name, config_key)
    info = read_checkpoint_config(directory)
    config = ComPoseConfig(**info["model"])
    if backbone_id:
        config = config.model_copy(update={"backbone_id": backbone_id})
    model = ComPoseNet(config)
    state = load_file(os.path.join(directory, WEIGHTS_FILE))
    expected = model.trainable_state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise CheckpointError(
            f"{config_key}: {name!r} does not match its architecture: "
            f"missing {missing[:5]}, unexpected {unexpected[:5]}"
        )
    model.load_state_dict(state, strict=False)
    return model.to(device).eval()
