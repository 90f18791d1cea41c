"""``synthetic`` backends: ground truth of a generated corpus plus controlled estimator noise.

They let every downstream stage see realistic inputs (masks with boundary errors, flicker and
misses; point maps with depth noise, an unknown scale and holes; hand joints with jitter,
articulation bias and dropped frames) while the truth stays known.
"""
