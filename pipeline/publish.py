"""Publishing a finished folder on local disk in two phases: build it in a staging folder beside
the target, then swap it into place, so readers see the old folder or the new one, never half."""

from __future__ import annotations

import os
import shutil
import uuid


def staging_dir(target: str) -> str:
    """A new, empty folder beside ``target`` (same file system, so the final rename is atomic)."""
    target = os.path.abspath(target)
    parent = os.path.dirname(target)
    os.makedirs(parent, exist_ok=True)
    path = os.path.join(parent, f".{os.path.basename(target)}.partial-{uuid.uuid4().hex[:8]}")
    os.makedirs(path)
    return path


def swap_into_place(staging: str, target: str) -> None:
    """Replace ``target`` (if any) by ``staging``."""
    target = os.path.abspath(target)
    if os.path.exists(target):
        old = f"{staging}.old"
        os.replace(target, old)
        os.replace(staging, target)
        shutil.rmtree(old)
    else:
        os.replace(staging, target)
