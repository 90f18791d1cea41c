"""The classical mask's score: how far the seeds the hand finds around a frame confirm its mask, not the mask's
overlap with itself from frame to frame (which a mask carried onto a still patch of background keeps high)."""

from __future__ import annotations

import numpy as np

from workers.backends.mask.boxed import BoxedMask
from workers.backends.mask.classical import hand_support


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
