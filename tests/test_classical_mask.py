"""The classical mask's score: how far the seeds the hand finds around a frame confirm its mask, not the mask's
overlap with itself from frame to frame (which a mask carried onto a still patch of background keeps high)."""

from __future__ import annotations

import cv2
import numpy as np

from workers.backends.mask.boxed import BoxedMask
from workers.backends.mask.classical import grabcut, hand_support


def _square(x: int, y: int, size: int = 12, shape: tuple[int, int] = (30, 40)) -> BoxedMask:
    mask = np.zeros(shape, bool)
    mask[y : y + size, x : x + size] = True
    return BoxedMask(mask)


def test_a_mask_the_hands_seeds_do_not_find_scores_zero_however_steady_it_is():
    seeds = {k: _square(2 + k, 2) for k in range(8)}  # the held object, found again as the hand carries it
    background_patch = _square(26, 16)  # what optical flow carries steadily while the hand holds something else
    assert hand_support(background_patch, 4, seeds, window=4) == 0.0
    assert hand_support(seeds[4], 4, seeds, window=4) > 0.5
    assert hand_support(seeds[4], 20, seeds, window=4) == 0.0, "no hand near in time: nothing confirms it"
    half = BoxedMask(seeds[4].mask & (np.arange(40) < 8)[None, :])  # half the object: confirmed in part
    assert 0.0 < hand_support(half, 4, seeds, window=4) < hand_support(seeds[4], 4, seeds, window=4)


def test_grabcut_gives_a_frame_the_same_mask_whatever_ran_before_it():
    """GrabCut starts its colour models by k-means from OpenCV's global random state: without a fixed seed a
    frame's mask would depend on the frames and videos segmented before it in the same process (this image's
    mask did, before the seed was fixed)."""
    rng = np.random.default_rng(3)
    shape = (60, 80)
    blobs = cv2.resize(rng.uniform([0, 60, 60], [120, 255, 255], (4, 5, 3)).astype(np.float32), (80, 60))
    rgb = np.clip(blobs + rng.normal(0, 25, (*shape, 3)), 0, 255).astype(np.uint8)  # a noisy green-blue scene
    rgb[20:40, 25:55] = np.clip(rng.normal([200, 60, 60], 40, (20, 30, 3)), 0, 255).astype(np.uint8)  # a red object
    labels = np.full(shape, cv2.GC_BGD, np.uint8)
    labels[8:52, 12:68] = cv2.GC_PR_BGD
    labels[17:43, 22:58] = cv2.GC_PR_FGD
    other = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
    first = grabcut(rgb, labels, 2)
    for _ in range(3):
        grabcut(other, labels, 2)
    assert first[20:40, 25:55].mean() > 0.8 and np.array_equal(grabcut(rgb, labels, 2), first)
