"""ComPose: the complementary pose network (object ICP + weighted-Procrustes hand rotation fused
by a learned alpha; centroid translation plus a learned residual), its losses, training,
checkpoints and per-video inference."""
