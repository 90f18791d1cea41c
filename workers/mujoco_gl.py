"""Importing MuJoCo with OpenGL chosen, without breaking later imports of Triton.

MuJoCo under ``MUJOCO_GL=osmesa`` loads Mesa's OSMesa, whose llvmpipe carries its own LLVM;
Triton (imported by ``torch._dynamo``, hence by transformers' model code) carries another, and
loading it after Mesa crashes the process with a segmentation fault. Loading Triton first is safe,
so every MuJoCo import in this project goes through ``import_mujoco``: a worker that ran the robot
checks or the renderer can still load a transformers model afterwards.
"""

from __future__ import annotations

import contextlib
import os


def import_mujoco():
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    if os.environ["MUJOCO_GL"] == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    with contextlib.suppress(ImportError):
        import triton  # noqa: F401  (see the module docstring)
    import mujoco

    return mujoco
