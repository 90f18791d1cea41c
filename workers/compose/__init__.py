"""ComPose: the complementary pose network (object ICP + weighted-Procrustes hand rotation fused
by a learned alpha; centroid translation plus a learned residual), its losses, training,
checkpoints and per-video inference."""

import os

SHIPPED_CPU_CHECKPOINT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "checkpoints", "cpu")
"""The ``cpu`` checkpoint shipped with the package: the compose stage's default (defined here, without torch,
because the stage's cache key needs it on every run)."""
