"""Masks with their boxes, so that comparing two counts pixels only where their boxes meet: the mask
backends compare a frame's mask with its neighbours' (tracking, scores) many times a video."""

from __future__ import annotations

import numpy as np


def mask_box(mask: np.ndarray) -> tuple[slice, slice] | None:
    """The (rows, columns) slices of the box around a mask's pixels (None for an empty mask)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return None
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


class BoxedMask:
    """A mask with its box and area, so that the overlap of two is counted inside their boxes' intersection."""

    def __init__(self, mask: np.ndarray):
        self.mask, self.box, self.area = mask, mask_box(mask), int(mask.sum())

    def iou(self, other: BoxedMask) -> float:
        if self.box is None or other.box is None:
            return 0.0
        rows = slice(max(self.box[0].start, other.box[0].start), min(self.box[0].stop, other.box[0].stop))
        cols = slice(max(self.box[1].start, other.box[1].start), min(self.box[1].stop, other.box[1].stop))
        both = (
            int((self.mask[rows, cols] & other.mask[rows, cols]).sum())
            if rows.stop > rows.start and cols.stop > cols.start
            else 0
        )
        return both / max(1, self.area + other.area - both)
