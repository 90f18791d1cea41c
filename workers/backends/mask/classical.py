"""mask ``classical``: the held object's mask without any learned segmenter weights.

Seeded at the hand, as the paper picks the instance nearest the hand: the hands stage's joints say
where the hand is; the object is assumed to sit between the palm and the fingertips,
so GrabCut (OpenCV) starts from a disc there as probable foreground, the hand's skeleton drawn thick
as certain background, and a box around both. The frame whose seed gives the most confident result
(the share of the seed disc that GrabCut keeps, less the share of the mask touching the box's edge)
anchors the video; the mask is then propagated both ways with dense optical flow (Farneback),
each warped mask re-fitted by GrabCut to the new frame. A propagated mask that collapses is
re-seeded from the hand.

The score says how far the hand confirms the mask: the mean IoU of the mask with the seeds of the
frames within ``support_window`` (0 where no hand is near in time). A mask carried by optical flow onto
a still patch of background agrees with itself from frame to frame, so its overlap with the previous
mask would reward it; the seeds the hand finds around it do not.

How good it is: on the synthetic corpus the tests measure a mean IoU against the true visible
object mask (see the README for the figure); it fails when the hand holds the object from behind
(the disc misses it), on objects coloured like skin or the background, and before the hand reaches
the object, where only propagation backwards from the anchor can help. Use SAM-class segmenters for
real footage.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from pipeline import progress
from pipeline.corpus import VideoItem
from workers.backends import BackendParams
from workers.backends.mask.boxed import BoxedMask
from workers.geometry.hand import HAND_BONES, KNUCKLE_LINE, grasp_centre, hand_scale
from workers.tracks import Frames, HandTrack, MaskTrack

SKELETON = HAND_BONES + KNUCKLE_LINE


class Params(BackendParams):
    name: Literal["classical"] = "classical"
    grabcut_iterations: int = Field(4, ge=1, description="GrabCut iterations per fit")
    seed_radius: float = Field(
        0.6, gt=0, description="seed disc radius as a fraction of the wrist-to-fingertips distance"
    )
    min_keep: float = Field(
        0.3, ge=0, le=1, description="a propagated mask smaller than this share of the previous one is re-seeded"
    )
    support_window: int = Field(
        4, ge=0, description="a mask scores by its agreement with the seeds of this many frames each way"
    )

    def identity(self) -> dict[str, Any]:
        """Output changes that no parameter shows, for the cache key: 2 since GrabCut is seeded (``GRABCUT_SEED``),
        after the score from the hand's seeds."""
        return {"version": 2}


GRABCUT_SEED = 0
"""GrabCut starts its colour models by k-means from OpenCV's global random state; seeded before every fit, a
frame's mask does not depend on what was segmented before it in the process (a resumed run, Ray's scheduling)."""
SUPPORT_STRIDE = 4  # masks and seeds are compared on every 4th pixel each way: the agreement of whole regions


def seed_labels(
    shape: tuple[int, int], joints: np.ndarray, radius_fraction: float
) -> tuple[np.ndarray, np.ndarray, tuple]:
    """GrabCut labels from a hand: (labels, seed disc, rect)."""
    import cv2

    height, width = shape
    scale = max(4.0, hand_scale(joints))
    centre = grasp_centre(joints)
    radius = radius_fraction * scale
    labels = np.full(shape, cv2.GC_PR_BGD, np.uint8)
    disc = np.zeros(shape, np.uint8)
    cv2.circle(disc, tuple(int(v) for v in np.round(centre)), int(round(radius)), 1, -1)
    labels[disc > 0] = cv2.GC_PR_FGD
    skeleton = np.zeros(shape, np.uint8)
    for a, b in SKELETON:
        cv2.line(
            skeleton,
            tuple(int(v) for v in np.round(joints[a])),
            tuple(int(v) for v in np.round(joints[b])),
            1,
            max(2, int(scale / 8)),
        )
    labels[skeleton > 0] = cv2.GC_BGD
    points = np.vstack([joints, centre + radius * np.array([[1, 0], [-1, 0], [0, 1], [0, -1]])])
    low = np.clip(points.min(axis=0) - 0.3 * scale, 0, [width - 1, height - 1]).astype(int)
    high = np.clip(points.max(axis=0) + 0.3 * scale, 0, [width - 1, height - 1]).astype(int)
    outside = np.ones(shape, bool)
    outside[low[1] : high[1] + 1, low[0] : high[0] + 1] = False
    labels[outside] = cv2.GC_BGD
    return labels, disc > 0, (low, high)


def grabcut(rgb: np.ndarray, labels: np.ndarray, iterations: int) -> np.ndarray:
    import cv2

    if not (labels == cv2.GC_PR_FGD).any() and not (labels == cv2.GC_FGD).any():
        return np.zeros(labels.shape, bool)
    labels = labels.copy()
    background, foreground = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(GRABCUT_SEED)
    try:
        cv2.grabCut(
            cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
            labels,
            None,
            background,
            foreground,
            iterations,
            cv2.GC_INIT_WITH_MASK,
        )
    except cv2.error:
        return np.zeros(labels.shape, bool)
    return (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)


def largest_component_near(mask: np.ndarray, point: np.ndarray | None) -> np.ndarray:
    import cv2

    count, components = cv2.connectedComponents(mask.astype(np.uint8))
    if count <= 1:
        return mask
    sizes = np.bincount(components.ravel())[1:]
    if point is not None:
        x, y = np.clip(np.round(point).astype(int), 0, [mask.shape[1] - 1, mask.shape[0] - 1])
        if components[y, x] > 0:
            return components == components[y, x]
    return components == (1 + int(np.argmax(sizes)))


def refit(rgb: np.ndarray, prior: np.ndarray, joints: np.ndarray | None, iterations: int) -> np.ndarray:
    """GrabCut started from a propagated mask: its core is probable foreground, a ring around it probable background."""
    import cv2

    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
    labels = np.full(prior.shape, cv2.GC_BGD, np.uint8)
    grown = cv2.dilate(prior.astype(np.uint8), kernel, iterations=3) > 0
    labels[grown] = cv2.GC_PR_BGD
    labels[cv2.erode(prior.astype(np.uint8), kernel) > 0] = cv2.GC_PR_FGD
    if joints is not None:
        scale = max(4.0, hand_scale(joints))
        for a, b in SKELETON:
            cv2.line(
                labels,
                tuple(int(v) for v in np.round(joints[a])),
                tuple(int(v) for v in np.round(joints[b])),
                int(cv2.GC_BGD),
                max(2, int(scale / 8)),
            )
    mask = grabcut(rgb, labels, iterations)
    ys, xs = np.nonzero(prior)
    centre = np.array([xs.mean(), ys.mean()]) if len(xs) else None
    return largest_component_near(mask, centre)


def warp(mask: np.ndarray, previous_gray: np.ndarray, gray: np.ndarray) -> np.ndarray:
    """The mask carried from the previous frame to this one by dense optical flow."""
    import cv2

    flow = cv2.calcOpticalFlowFarneback(gray, previous_gray, None, 0.5, 3, 15, 3, 5, 1.2, 0)
    height, width = gray.shape
    grid_x, grid_y = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    carried = cv2.remap(mask.astype(np.float32), grid_x + flow[..., 0], grid_y + flow[..., 1], cv2.INTER_LINEAR)
    return carried > 0.5


def coarse(mask: np.ndarray) -> BoxedMask:
    return BoxedMask(mask[::SUPPORT_STRIDE, ::SUPPORT_STRIDE])


def hand_support(mask: BoxedMask, k: int, seeds: dict[int, BoxedMask], window: int) -> float:
    """The mean IoU of frame ``k``'s mask with the seeds within ``window`` frames of it (0 without any):
    how far what the hand finds around this frame confirms the mask."""
    near = [mask.iou(seeds[j]) for j in range(k - window, k + window + 1) if j in seeds]
    return float(np.mean(near)) if near else 0.0


class Backend:
    def __init__(self, params: Params):
        self.params = params

    def seed(self, rgb: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, float]:
        labels, disc, (low, high) = seed_labels(rgb.shape[:2], joints, self.params.seed_radius)
        mask = grabcut(rgb, labels, self.params.grabcut_iterations)
        mask = largest_component_near(mask, grasp_centre(joints))
        if not mask.any():
            return mask, 0.0
        edge = np.zeros_like(mask)
        edge[low[1], :] = edge[high[1], :] = edge[:, low[0]] = edge[:, high[0]] = True
        kept = (mask & disc).sum() / max(1, disc.sum())
        touching = (mask & edge).sum() / max(1, edge.sum())
        return mask, float(kept - touching)

    def segment(self, video: VideoItem, frames: Frames, hands: HandTrack) -> MaskTrack:
        import cv2

        images = frames.images
        grays = [cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) for img in images]
        joints = [hands.joints_px_at(k) for k in range(len(images))]
        count = len(images)
        seeds = {}
        for k, j in enumerate(joints):  # progress: seeding is the first half of the work, propagation the second
            if j is not None:
                seeds[k] = self.seed(images[k], j)
            progress.advance(k + 1, 2 * count)
        masks: list[np.ndarray | None] = [None] * len(images)
        if not seeds:
            return MaskTrack(masks, np.zeros(count))
        anchor = max(seeds, key=lambda k: seeds[k][1])
        masks[anchor] = seeds[anchor][0]
        propagated = 1
        for order in (range(anchor + 1, len(images)), range(anchor - 1, -1, -1)):
            previous = anchor
            for k in order:
                propagated += 1
                progress.advance(count + propagated, 2 * count)
                prior = masks[previous]
                if prior is None:
                    if k in seeds and seeds[k][1] > 0:
                        masks[k] = seeds[k][0]
                    previous = k
                    continue
                mask = refit(images[k], warp(prior, grays[previous], grays[k]), joints[k], 2)
                if mask.sum() < self.params.min_keep * prior.sum() and k in seeds and seeds[k][1] > 0:
                    mask = seeds[k][0]
                masks[k] = mask if mask.any() else None
                previous = k
        found = {k: coarse(mask) for k, (mask, _) in seeds.items() if mask.any()}
        window = self.params.support_window
        scores = [0.0 if mask is None else hand_support(coarse(mask), k, found, window) for k, mask in enumerate(masks)]
        return MaskTrack(masks, np.array(scores))
