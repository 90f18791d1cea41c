"""mask ``rgbd``: the held object's mask from captured depth and the hand's joints, with no learned weights.

Per frame, on the capture's depth (the manifest's ``depth_uri``):
1. the support plane (the table) is found by RANSAC on a sample of the frame's points and removed;
   one plane per frame, so a moving camera needs nothing else;
2. the hand is removed in 3D: a pixel is hand where its point lies within ``bone_radius_m`` of one of
   the hand's bone axes (with ``skin_colour``: within ``shell_m`` and of the skin's colour; the hands
   stage's camera-frame joints, shifted to the depth when they sit off it by more than a few
   centimetres). A finger *behind* the object removes nothing of it, unlike a 2D drawing of the skeleton;
3. what is left falls apart at depth discontinuities into 3D-connected regions, less the hand's rim
   (pixels blending the skin with what lies behind, which escape the skin test: regions lying almost
   wholly within a few pixels of the removed hand and at its depth, ``rim_share``); the held object is
   the union of the regions that touch a finger (points within ``contact_m`` of a finger's axis),
   nearer than ``max_object_m`` to the grasp;
4. frames where no region touches the hand (before the grasp, after the release, a hand not found)
   keep the regions that the neighbouring frame's mask covers, carried forwards and backwards from
   the frames in contact; where nothing is covered the frame has no mask (an object-absent state,
   not a guess);
5. with ``still_parts``, the camera's motion comes from the scene away from the hand
   (``workers.geometry.odometry``; the object is one of RANSAC's outliers), and each region's points
   are checked against the depth and colour of views up to ``still_gaps`` frames away: a region that
   stayed put in the world is dropped from a mask where another of its regions moved (a second object
   a finger passes), and the track does not move onto a thing the hand touches that never moved.
   Where the camera's motion cannot be solved, nothing is dropped.

The per-frame score is the mask's agreement with its neighbours (the larger IoU with the previous
or next frame's mask), times 1 in contact with the hand and ``carried_weight`` where it was only
carried: a frame whose object is hidden or lost scores low instead of being a confident wrong mask.
A mask carried to over ``carried_growth`` times what the hand last held is dropped (``without_creep``):
it has crept onto something else, such as a still thing beside an object rolled out of sight.

Needs depth aligned with the RGB frames (registered RGB-D); the ``classical`` backend is the RGB-only
fallback. Figures: ``bench/mask_quality.py`` (IoU per object family, against the true visible masks
of synthetic clips) and ``bench/mask_speed.py``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field

from pipeline import progress
from pipeline.corpus import VideoItem
from workers.backends import BackendParams
from workers.backends.captured_depth import captured_depths
from workers.backends.mask.boxed import BoxedMask, mask_box
from workers.geometry.camera import backproject_pixels
from workers.geometry.hand import HAND_BONES, KNUCKLE_LINE
from workers.geometry.odometry import (
    MOVING_MARGIN_PX,
    CameraMotion,
    depth_agreement,
    moving_region,
    rgbd_odometry,
)
from workers.geometry.support_plane import MIN_SHARE, TOLERANCE_M, plane_pixels, points_of
from workers.tracks import Frames, HandTrack, MaskTrack

SHIFT_M = 0.03
"""Joints whose median gap to the captured depth is larger than this are moved onto it (``joints_on_depth``)."""
COLOUR_FRAMES = 6
"""Frames (spread over the video) that the skin and object colours are learnt from."""
DISTANCE_STEP_M = 0.001
"""Distances to the hand's axes are measured on a grid of about this spacing on the hand (every pixel
of a small hand; every few of a large one) and shared by the pixels of each cell."""
FINGER_BONES = [bone for bone in HAND_BONES if 0 not in bone]
"""The phalanges and the thumb: what a held object touches (the wrist end of the palm also meets a forearm)."""
PALM_BONES = [bone for bone in HAND_BONES if 0 in bone] + KNUCKLE_LINE + [(0, 21), (0, 22), (0, 23)]
"""The palm's outline, and three segments from the wrist to points between the knuckles (joints 21-23,
``with_palm_points``) that fill it."""
STILL_GRID_PX = 160
"""``still_parts`` compares depths on a grid of about this many samples across the frame."""
STILL_SHARE = 0.85
"""A region whose compared points agree with the other views' depth at least this often stayed put."""
MOVING_SHARE = 0.5
"""A region whose compared points agree this often or less moved."""
STILL_COLOUR = 12
"""Largest CIELAB channel difference (0-255 units) of a point that stayed put."""
ODOMETRY_WIDTH_PX = 640
"""``still_parts`` tracks the camera on frames about this wide (every second pixel of 1280-px frames)."""
MIN_VERDICTS = 30
"""A region is judged still or moving on at least this many compared points."""
COLOUR_BINS = 8 * 16 * 16
"""The skin and object colour histograms' bins (``colour_bins``)."""
RIM_PX = 2
"""``rim_share`` looks this many pixels (of 640-px frames) round the removed hand for its rim."""
RIM_DEPTH_M = 0.01
"""A pixel of the hand's rim lies within this depth of the removed hand pixels next to it."""


class Params(BackendParams):
    name: Literal["rgbd"] = "rgbd"
    seed: int = Field(0, description="the plane fit's random sample")
    plane_tolerance_m: float = Field(
        TOLERANCE_M, gt=0, description="points this close to the support plane (plus 1 % of their depth) are the plane"
    )
    min_plane_share: float = Field(
        MIN_SHARE, ge=0, le=1, description="a plane holding less than this share of the frame's points is not removed"
    )
    edge_jump_m: float = Field(
        0.012, gt=0, description="neighbouring pixels whose depths differ by more (plus 2 % of depth) are not connected"
    )
    bone_radius_m: float = Field(0.011, gt=0, description="points within this of a finger bone's axis are hand")
    palm_radius_m: float = Field(0.018, gt=0, description="points within this of the palm's axes are hand")
    contact_m: float = Field(0.025, gt=0, description="points within this of a finger's axis touch the hand")
    min_contact_px: int = Field(8, ge=1, description="a region touches the hand with at least this many pixels")
    skin_colour: bool = Field(
        True, description="within shell_m of the hand, tell hand from object by colour (else by geometry alone)"
    )
    skin_core_m: float = Field(0.006, gt=0, description="the skin colour is learnt from pixels this close to the axes")
    shell_m: float = Field(0.03, gt=0, description="how far from the hand's axes a skin-coloured pixel is still hand")
    rim_share: float = Field(
        0.9,
        ge=0,
        le=1,
        description="a region lying this share or more within a few pixels of the removed hand, at the hand's "
        "depth, is the hand's rim (pixels of blended colour) and is dropped (0: none dropped)",
    )
    carry_px: float = Field(
        8.0, gt=0, description="image motion allowed between frames for a carried mask (640-px frames)"
    )
    max_shell_share: float = Field(
        0.8,
        gt=0,
        le=1,
        description="a region lying more than this share within shell_m of the hand is a rest of the hand",
    )
    max_object_m: float = Field(
        0.25, gt=0, description="regions whose median point is farther than this from the grasp are not the object"
    )
    carry_overlap: float = Field(
        0.5, gt=0, le=1, description="a region is carried when it and the neighbouring mask share this part of either"
    )
    start_window: int = Field(
        8,
        ge=1,
        description="the track starts where the held regions agree most with those of this many frames each way",
    )
    hand_gap: int = Field(2, ge=0, description="a hand missing for at most this many frames is interpolated")
    min_keep: float = Field(0.3, gt=0, le=1, description="a carried mask under this share of the last one is lost")
    carry_gap: int = Field(3, ge=0, description="frames without a mask over which the last mask is still carried")
    carried_weight: float = Field(0.7, ge=0, le=1, description="score factor of a mask carried without contact")
    carried_growth: float = Field(
        5.0,
        ge=0,
        description="a mask carried without contact to over this many times the mask of the nearest frame in "
        "contact is dropped (0: never): it has crept onto something the hand never held",
    )
    still_parts: bool = Field(
        True,
        description="drop the parts of the mask that stay put in the world (the camera's motion from the still "
        "scene taken out) while another part moves: a second object a finger passes",
    )
    still_gaps: list[int] = Field(
        [3, 6, 12, 24],
        min_length=1,
        description="still_parts compares each frame with the frames this many before and after: a part is still "
        "when every one that sees it agrees and the farthest is the largest gap away, moving when one disagrees",
    )
    still_m: float = Field(
        0.008, gt=0, description="a point whose depth agrees this well (plus 1 % of depth) in the other view stayed put"
    )

    def identity(self) -> dict[str, Any]:
        """Output changes that no parameter shows, for the cache key: 2 since the track's start leaves out the
        regions that stayed put."""
        return {"version": 2}


def without_creep(masks: list[BoxedMask | None], in_contact: np.ndarray, growth: float) -> list[BoxedMask | None]:
    """The masks with those carried without contact to over ``growth`` times the area of the nearest frame
    in contact removed (0: none removed): a carried mask that grew well beyond what the hand held has crept
    onto something else (a still thing beside an object rolled out of view), and the object is not seen."""
    touched = np.flatnonzero(in_contact)
    if growth <= 0 or not len(touched):
        return masks
    kept: list[BoxedMask | None] = []
    for k, mask in enumerate(masks):
        held = masks[touched[np.argmin(np.abs(touched - k))]]
        crept = mask is not None and held is not None and not in_contact[k] and mask.area > growth * held.area
        kept.append(None if crept else mask)
    return kept


def mask_scores(masks: list[BoxedMask | None], in_contact: np.ndarray, carried_weight: float) -> np.ndarray:
    """Per frame the mask's agreement with its neighbours (the larger IoU with the previous or next frame's
    mask), times ``carried_weight`` where it was only carried; 0 without a mask."""
    count = len(masks)
    scores = np.zeros(count)
    for k, mask in enumerate(masks):
        if mask is None:
            continue
        agreement = [
            mask.iou(other)
            for other in (masks[k - 1] if k else None, masks[k + 1] if k + 1 < count else None)
            if other is not None
        ]
        weight = 1.0 if in_contact[k] else carried_weight
        scores[k] = weight * (max(agreement) if agreement else 0.5)
    return scores


@dataclass
class FrameRegions:
    """One frame's candidate regions: labels (H, W) int32 (0: none) and, per label, what decides."""

    labels: np.ndarray
    held: np.ndarray  # (L + 1,) bool: touches a finger, lies near the grasp and is not a rest of the hand
    touching: np.ndarray  # (L + 1,) bool: touches a finger
    sizes: np.ndarray  # (L + 1,)
    still: np.ndarray | None = None  # (L + 1,) bool: stayed put in the world (``still_parts``)
    moving: np.ndarray | None = None  # (L + 1,) bool: moved in the world

    def held_mask(self) -> np.ndarray | None:
        return np.take(self.held, self.labels) if self.held.any() else None  # take: a fast gather

    def moving_held_mask(self) -> np.ndarray | None:
        """The held regions less those that stayed put (all of them without the still test), or None."""
        held = self.held if self.still is None else self.held & ~self.still
        return np.take(held, self.labels) if held.any() else None


def joints_on_depth(joints_cam: np.ndarray, joints_px: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The hand's camera-frame joints, shifted along the viewing rays onto the captured depth when the
    hands stage placed them off it by more than ``SHIFT_M`` (a monocular hand's distance is uncertain by
    centimetres): by the median gap between the depth seen at the joints' pixels and their own depth."""
    height, width = depth.shape
    px = np.clip(np.round(joints_px).astype(int), 0, [width - 1, height - 1])
    seen = depth[px[:, 1], px[:, 0]]
    usable = seen > 0
    if usable.sum() < 5:
        return joints_cam
    offset = float(np.median(seen[usable] - joints_cam[usable, 2]))
    if abs(offset) < SHIFT_M:
        return joints_cam
    return joints_cam * ((joints_cam[:, 2] + offset) / joints_cam[:, 2])[:, None]


def with_palm_points(joints: np.ndarray) -> np.ndarray:
    """(24, k) joints (camera points or pixels): the 21 and the midpoints between neighbouring knuckles (the
    ends of ``PALM_BONES``' fill)."""
    return np.vstack([joints, 0.5 * (joints[[5, 9, 13]] + joints[[9, 13, 17]])])


def bone_distances(
    points: np.ndarray, joints: np.ndarray, joints_px: np.ndarray, bones: list[tuple[int, int]], reach_px: float
) -> np.ndarray:
    """(h, w) distance of each point of a (3, h, w) patch (pixel coordinates relative to the patch) to the
    nearest of the bones' axes (segments between joints); each bone is measured only within ``reach_px``
    of its image segment, inf elsewhere (squared distances until the end: one square root per pixel)."""
    height, width = points.shape[1:]
    best = np.full((height, width), np.inf, np.float32)
    for a, b in bones:
        low = np.maximum(np.floor(np.minimum(joints_px[a], joints_px[b]) - reach_px), 0).astype(int)
        high = np.minimum(np.ceil(np.maximum(joints_px[a], joints_px[b]) + reach_px) + 1, [width, height]).astype(int)
        if (high <= low).any():
            continue
        window = (slice(low[1], high[1]), slice(low[0], high[0]))
        start, axis = joints[a].astype(np.float32), (joints[b] - joints[a]).astype(np.float32)
        offset = [plane[window] - origin for plane, origin in zip(points, start)]
        t = offset[0] * axis[0] + offset[1] * axis[1] + offset[2] * axis[2]
        t /= max(float(axis @ axis), 1e-12)
        np.clip(t, 0.0, 1.0, out=t)
        squared = np.zeros_like(t)
        for along, direction in zip(offset, axis):
            np.subtract(along, t * direction, out=along)
            np.multiply(along, along, out=along)
            squared += along
        np.minimum(best[window], squared, out=best[window])
    return np.sqrt(best)


def depth_breaks(depth: np.ndarray, jump: float) -> np.ndarray:
    """(H, W) bool: pixels on the far side of a depth discontinuity with a 4-neighbour (or without depth)."""
    breaks = depth <= 0
    limit = 0.02 * depth
    limit += jump
    right = depth[:, 1:] - depth[:, :-1]
    breaks[:, 1:] |= right > limit[:, :-1]
    breaks[:, :-1] |= np.negative(right, out=right) > limit[:, 1:]
    down = depth[1:, :] - depth[:-1, :]
    breaks[1:, :] |= down > limit[:-1, :]
    breaks[:-1, :] |= np.negative(down, out=down) > limit[1:, :]
    return breaks


@dataclass
class HandZone:
    """The pixels near one frame's hand: a box, which of its pixels have depth, and their distances to the
    finger and palm axes (metres)."""

    box: tuple[slice, slice]
    inside: np.ndarray  # (h, w) bool
    finger: np.ndarray  # (n,) for the inside pixels
    palm: np.ndarray  # (n,)
    grasp: np.ndarray  # (3,) camera frame


def hand_zone(
    points: np.ndarray, valid: np.ndarray, joints_cam: np.ndarray, joints_px: np.ndarray, reach_m: float, fx: float
) -> HandZone:
    joints = with_palm_points(joints_on_depth(joints_cam, joints_px, points[2]))
    grasp = 0.5 * (joints[[4, 8, 12, 16, 20]].mean(axis=0) + joints[[5, 9, 13, 17]].mean(axis=0))
    reach = fx * reach_m / max(float(joints[:, 2].min()), 0.05)
    height, width = valid.shape
    low = np.maximum(np.floor(joints_px.min(axis=0) - reach), 0).astype(int)
    high = np.minimum(np.ceil(joints_px.max(axis=0) + reach), [width - 1, height - 1]).astype(int)
    box = (slice(low[1], high[1] + 1), slice(low[0], high[0] + 1))
    inside = valid[box]
    stride = max(1, int(fx * DISTANCE_STEP_M / max(float(np.median(joints[:, 2])), 0.05)))
    patch_px = (with_palm_points(joints_px) - low) / stride
    patch = points[:, box[0], box[1]][:, ::stride, ::stride]

    def full(distances: np.ndarray) -> np.ndarray:
        grown = np.repeat(np.repeat(distances, stride, axis=0), stride, axis=1)
        return grown[: inside.shape[0], : inside.shape[1]][inside]

    return HandZone(
        box,
        inside,
        full(bone_distances(patch, joints, patch_px, FINGER_BONES, reach / stride)),
        full(bone_distances(patch, joints, patch_px, PALM_BONES, reach / stride)),
        grasp,
    )


def colour_bins(rgb: np.ndarray) -> np.ndarray:
    """(...,) int: each pixel's bin of a coarse CIELAB histogram (8 lightness x 16 x 16 chroma bins)."""
    import cv2

    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB) if rgb.ndim == 3 else rgb
    return (lab[..., 0] >> 5).astype(np.int32) * 256 + (lab[..., 1] >> 4).astype(np.int32) * 16 + (lab[..., 2] >> 4)


@dataclass(frozen=True)
class ColourHistogram:
    """A smoothed, normalised colour histogram (``colour_bins``): how likely each colour is under a model."""

    density: np.ndarray  # (COLOUR_BINS,)

    @classmethod
    def fit(cls, bins: np.ndarray, min_samples: int = 50) -> ColourHistogram | None:
        from scipy.ndimage import gaussian_filter

        if len(bins) < min_samples:
            return None
        counts = np.bincount(bins, minlength=COLOUR_BINS).astype(np.float64).reshape(8, 16, 16)
        smooth = gaussian_filter(counts, sigma=(0.7, 1.0, 1.0), mode="nearest") + 1e-3
        return cls((smooth / smooth.sum()).ravel())


@dataclass(frozen=True)
class HandColours:
    """The video's skin and object colours: near the hand, a pixel is hand when its colour is likelier
    under the skin's histogram than under the object's (or, without an object model, common in the skin)."""

    skin: ColourHistogram
    object: ColourHistogram | None

    @classmethod
    def fit_from_bins(cls, skin: np.ndarray, held: np.ndarray) -> HandColours | None:
        """From the ``colour_bins`` of pixels on the hand and of the held object (None without enough skin)."""
        skin_model = ColourHistogram.fit(skin)
        return None if skin_model is None else cls(skin_model, ColourHistogram.fit(held))

    def is_skin(self, bins: np.ndarray) -> np.ndarray:
        skin = self.skin.density[bins]
        if self.object is None:
            return skin > 1.0 / len(self.skin.density)
        return skin > self.object.density[bins]


def absorb_breaks(labels: np.ndarray, depth: np.ndarray, on_break: np.ndarray, jump: float) -> None:
    """Give each pixel on the far side of a break the label of a 4-neighbour at its own depth (in place):
    the break separates surfaces without eating a pixel ring around every occluder. The neighbours are
    tried right, left, down, up, each pass seeing the labels the earlier ones gave; only the break's
    pixels are visited."""
    height, width = labels.shape
    ys, xs = np.nonzero(on_break)
    limit = jump + 0.02 * depth[ys, xs]
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        sy, sx = ys + dy, xs + dx
        inside = (sy >= 0) & (sy < height) & (sx >= 0) & (sx < width)
        ty, tx, sy, sx = ys[inside], xs[inside], sy[inside], sx[inside]
        source = labels[sy, sx]
        take = (labels[ty, tx] == 0) & (source > 0) & (np.abs(depth[sy, sx] - depth[ty, tx]) <= limit[inside])
        labels[ty[take], tx[take]] = source[take]


def hand_rim(
    labels: np.ndarray,
    sizes: np.ndarray,
    depth: np.ndarray,
    box: tuple[slice, slice],
    hand: np.ndarray,
    share: float,
    radius: int,
) -> np.ndarray:
    """(L + 1,) bool: the regions (``sizes``: their pixel counts in the frame) lying inside ``box`` of which
    ``share`` or more of the pixels lie within ``radius`` pixels of a removed hand pixel (``hand``, over
    ``box``) at about their own depth: the hand's rim, whose pixels blend the skin with what lies behind and
    escape the skin test, split off the background by the depth edge. An object's face behind the fingers
    lies deeper than they do; one touching the hand meets it along a line, not over its whole area."""
    import cv2

    window = depth[box]
    kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    nearest_low = cv2.erode(np.where(hand, window, np.float32(np.inf)).astype(np.float32), kernel)
    nearest_high = cv2.dilate(np.where(hand, window, np.float32(-np.inf)).astype(np.float32), kernel)
    near = (window >= nearest_low - RIM_DEPTH_M) & (window <= nearest_high + RIM_DEPTH_M)
    local = labels[box]
    on_rim = np.bincount(local[near], minlength=len(sizes))
    inside = np.bincount(local.ravel(), minlength=len(sizes))
    rim = (on_rim >= share * np.maximum(inside, 1)) & (inside == sizes)  # one reaching out of the box is more
    rim[0] = False
    return rim


def interior(labels: np.ndarray) -> np.ndarray:
    """(H, W) bool: labelled pixels whose four neighbours have their label (off a region's edge, where a
    pixel of registration error lands on the next surface); on the frame's border, every labelled pixel."""
    inside = labels > 0
    centre = labels[1:-1, 1:-1]
    inside[1:-1, 1:-1] &= (
        (centre == labels[:-2, 1:-1])
        & (centre == labels[2:, 1:-1])
        & (centre == labels[1:-1, :-2])
        & (centre == labels[1:-1, 2:])
    )
    return inside


class Backend:
    def __init__(self, params: Params):
        self.params = params

    def colours(self, video: VideoItem, frames: Frames, hands: HandTrack) -> HandColours | None:
        """The video's skin and object colours, from up to ``COLOUR_FRAMES`` frames with a hand: skin from
        the pixels within ``skin_core_m`` of its axes, the object from its held regions (found by geometry
        alone) farther than ``shell_m`` from them."""
        p = self.params
        with_hand = [k for k in range(len(frames)) if self.joints(hands, k) is not None]
        chosen = set(with_hand[:: max(1, len(with_hand) // COLOUR_FRAMES)][:COLOUR_FRAMES])
        rng = np.random.default_rng(p.seed)
        skin, held = [], []
        for k, depth in zip(sorted(chosen), captured_depths(video, frames, "stages.mask.backend", sorted(chosen))):
            joints = self.joints(hands, k)
            assert joints is not None
            bins = colour_bins(frames.images[k])
            points = points_of(depth, frames.intrinsics)
            zone = hand_zone(points, depth > 0, *joints, p.shell_m, frames.intrinsics[0])
            nearest = np.minimum(zone.finger, zone.palm)
            skin.append(bins[zone.box][zone.inside][nearest < p.skin_core_m])
            object_mask = self.regions(depth, frames.images[k], frames.intrinsics, joints, None, rng).held_mask()
            if object_mask is not None:
                near = np.zeros(zone.inside.shape, bool)
                near[zone.inside] = nearest < p.shell_m
                object_mask[zone.box] &= ~near
                held.append(bins[object_mask])
        empty = np.zeros(0, np.int32)
        return HandColours.fit_from_bins(
            np.concatenate(skin) if skin else empty, np.concatenate(held) if held else empty
        )

    @staticmethod
    def joints(hands: HandTrack, k: int) -> tuple[np.ndarray, np.ndarray] | None:
        joints_px = hands.joints_px_at(k)
        if joints_px is None or not np.isfinite(hands.joints_cam[k]).all():
            return None
        return hands.joints_cam[k], joints_px

    def regions(
        self,
        depth: np.ndarray,
        rgb: np.ndarray,
        intrinsics: tuple,
        joints: tuple[np.ndarray, np.ndarray] | None,
        colours: HandColours | None,
        rng: np.random.Generator,
    ) -> FrameRegions:
        import cv2
        from scipy.ndimage import find_objects

        p = self.params
        points = points_of(depth, intrinsics)
        valid = depth > 0
        free = valid & ~plane_pixels(points, valid, rng, p.plane_tolerance_m, p.min_plane_share)
        near_finger = np.zeros(depth.shape, bool)
        near_hand = np.zeros(depth.shape, bool)
        grasp = None
        removed_hand: tuple[tuple[slice, slice], np.ndarray] | None = None  # the hand's box and its pixels there
        if joints is not None:
            zone = hand_zone(points, free, *joints, max(p.shell_m, p.contact_m), intrinsics[0])
            grasp = zone.grasp
            nearest = np.minimum(zone.finger, zone.palm)
            if colours is None:
                is_hand = (zone.finger < p.bone_radius_m) | (zone.palm < p.palm_radius_m)
            else:
                is_hand = (nearest < p.shell_m) & colours.is_skin(colour_bins(rgb[zone.box])[zone.inside])
            hand = np.zeros(zone.inside.shape, bool)
            hand[zone.inside] = is_hand
            touching = np.zeros(zone.inside.shape, bool)
            touching[zone.inside] = (zone.finger < p.contact_m) & ~is_hand
            shell = np.zeros(zone.inside.shape, bool)
            shell[zone.inside] = (nearest < p.shell_m) & ~is_hand
            free[zone.box] &= ~hand
            removed_hand = (zone.box, hand)
            near_finger[zone.box] = touching
            near_hand[zone.box] = shell
        elif colours is not None:  # no hand to measure from: its skin-coloured pixels are not the object
            free &= ~colours.is_skin(colour_bins(rgb))
        on_break = free & depth_breaks(depth, p.edge_jump_m)
        count, labels = cv2.connectedComponents((free & ~on_break).astype(np.uint8), connectivity=4)
        absorb_breaks(labels, depth, on_break, p.edge_jump_m)
        sizes = np.bincount(labels.ravel(), minlength=count)
        if removed_hand is not None and p.rim_share > 0:
            hand_box, hand_pixels = removed_hand
            radius = max(1, round(RIM_PX * depth.shape[1] / 640))
            rim = hand_rim(labels, sizes, depth, hand_box, hand_pixels, p.rim_share, radius)
            if rim.any():  # the rim's regions lie inside the hand's box
                local = labels[hand_box]
                local[rim[local]] = 0
                sizes[rim] = 0
        held = np.zeros(count, bool)
        touching = np.zeros(count, bool)
        if grasp is not None and near_finger.any():
            contacts = np.bincount(labels[near_finger], minlength=count)
            in_shell = np.bincount(labels[near_hand], minlength=count)
            touching = contacts >= p.min_contact_px
            touching[0] = False
            not_hand = in_shell <= p.max_shell_share * sizes if colours is None else np.ones(count, bool)
            candidates = np.flatnonzero(touching & not_hand)
            boxes = find_objects(labels, max_label=int(candidates.max())) if len(candidates) else []
            for label in candidates:
                box = boxes[label - 1]  # a region's pixels lie in its box: compare labels there, not in the frame
                region = points[:, box[0], box[1]][:, labels[box] == label]
                if np.linalg.norm(np.median(region, axis=1) - grasp) <= p.max_object_m:
                    held[label] = True
        sizes[0] = 0
        return FrameRegions(labels.astype(np.int32, copy=False), held, touching, sizes)

    def mark_still(
        self,
        per_frame: list[FrameRegions],
        grids: list[tuple[np.ndarray, np.ndarray]],
        motion: CameraMotion,
        stride: int,
        intrinsics: tuple[float, float, float, float],
    ) -> None:
        """Set each frame's regions ``still`` and ``moving``: their points (on every ``stride``-th pixel) are
        carried by the camera's motion into the cameras ``still_gaps`` frames before and after and checked
        against the depth and colour seen there (``depth_agreement``; ``grids`` holds each frame's depth and
        CIELAB colour on those pixels). A region is still where it agrees with every view that can judge it
        (the object held still for a while moved before or after) and the farthest of them is the largest
        gap away (a face that came into view only when the object came to rest is not judged by the views
        before), moving where one view says it moved."""
        p = self.params
        fx, fy, cx, cy = intrinsics
        coarse = (fx / stride, fy / stride, cx / stride, cy / stride)
        for k, regions in enumerate(per_frame):
            labels = regions.labels[::stride, ::stride]
            depth, lab = grids[k]
            rows, cols = np.nonzero(interior(labels) & (depth > 0))
            count = len(regions.sizes)
            still = np.ones(count, bool)
            farthest = np.zeros(count)  # the farthest view (in frames) that judged each region
            moving = np.zeros(count, bool)
            if len(rows):
                z = depth[rows, cols].astype(np.float64)
                points = backproject_pixels(np.stack([cols, rows], axis=1) * stride, z, intrinsics)
                point_labels = labels[rows, cols]
                colours = lab[rows, cols]
                for j in sorted({k + sign * gap for gap in p.still_gaps for sign in (-1, 1)}):
                    if not 0 <= j < len(per_frame):
                        continue
                    rotation, translation = motion.between(k, j)
                    depth_j, lab_j = grids[j]
                    verdict = depth_agreement(
                        points, rotation, translation, depth_j, coarse, p.still_m, colours, lab_j, STILL_COLOUR
                    )
                    agree = np.bincount(point_labels, weights=verdict == 1, minlength=count)
                    decided = np.bincount(point_labels, weights=verdict != 0, minlength=count)
                    share = agree / np.maximum(decided, 1)
                    enough = decided >= MIN_VERDICTS
                    moving |= enough & (share <= MOVING_SHARE)
                    still &= ~enough | (share >= STILL_SHARE)
                    farthest = np.where(enough, np.maximum(farthest, abs(j - k)), farthest)
            regions.still = still & (farthest >= max(p.still_gaps)) & ~moving
            regions.moving = moving

    @staticmethod
    def without_still_parts(regions: FrameRegions, mask: np.ndarray) -> np.ndarray:
        """The mask less its regions that stayed put, where another of its regions moved."""
        if regions.still is None or regions.moving is None:
            return mask
        labels = np.unique(regions.labels[mask])
        labels = labels[labels > 0]
        drop = labels[regions.still[labels]]
        if not len(drop) or not regions.moving[labels].any():
            return mask
        return mask & ~np.isin(regions.labels, drop)

    @staticmethod
    def only_still(regions: FrameRegions, mask: np.ndarray) -> bool:
        """Whether the mask is, but for a few pixels, regions that stayed put (``still_parts``): a thing the hand
        touches in passing (the few pixels are splinters too small to judge)."""
        if regions.still is None:
            return False
        return int(regions.still[regions.labels[mask]].sum()) >= STILL_SHARE * int(mask.sum())

    def carried(self, regions: FrameRegions, previous: np.ndarray) -> np.ndarray | None:
        """The regions that the neighbouring frame's mask covers (by ``carry_overlap`` of their pixels, or
        that hold that share of the mask), cut to that mask grown by ``carry_px`` (the image motion allowed
        between two frames): a region that merged with an undetected hand is not carried whole."""
        import cv2

        covered = np.bincount(regions.labels[previous], minlength=len(regions.sizes))
        share = np.maximum(covered / np.maximum(regions.sizes, 1), covered / max(1, int(previous.sum())))
        keep = share >= self.params.carry_overlap
        keep[0] = False
        if not keep.any():
            return None
        radius = max(1, int(round(self.params.carry_px * max(previous.shape) / 640)))
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        box = mask_box(previous)
        if box is None:
            return None
        rows = slice(max(0, box[0].start - radius), min(previous.shape[0], box[0].stop + radius))
        cols = slice(max(0, box[1].start - radius), min(previous.shape[1], box[1].stop + radius))
        mask = np.zeros(previous.shape, bool)  # nothing farther than the radius from the last mask's box is kept
        mask[rows, cols] = keep[regions.labels[rows, cols]] & (
            cv2.dilate(previous[rows, cols].astype(np.uint8), kernel) > 0
        )
        return mask if mask.sum() >= self.params.min_keep * previous.sum() else None

    def track(self, per_frame: list[FrameRegions]) -> tuple[list[np.ndarray | None], np.ndarray]:
        """The object's mask per frame, and whether it touched the hand there.

        Starts at the frame whose held regions agree most with those of the ``start_window`` frames each
        way (an object the hand only brushes past agrees briefly), the regions that stayed put left out (a
        still thing brushed on the way agrees perfectly, and the held object moves), and walks both ways:
        each frame keeps what the previous mask carries (lost when under ``min_keep`` of it), joined with the
        held regions where they share a region; the hand re-seeds the track only where nothing is carried.
        A mask lost for longer than ``carry_gap`` frames is not carried over the gap."""
        p = self.params
        count = len(per_frame)
        held = [regions.held_mask() for regions in per_frame]
        masks: list[np.ndarray | None] = [None] * count
        in_contact = np.zeros(count, bool)
        if not any(h is not None for h in held):
            return masks, in_contact
        moved = [regions.moving_held_mask() for regions in per_frame]  # a still thing brushed is not the start
        if not any(m is not None for m in moved):
            moved = held
        boxed = [None if h is None else BoxedMask(h) for h in moved]

        def agreement(k: int, j: int) -> float:
            a, b = boxed[k], boxed[j] if 0 <= j < count else None
            return 0.0 if a is None or b is None else a.iou(b)

        start = max(
            (k for k in range(count) if moved[k] is not None),
            key=lambda k: sum(agreement(k, j) for j in range(k - p.start_window, k + p.start_window + 1) if j != k),
        )
        masks[start], in_contact[start] = self.without_still_parts(per_frame[start], held[start]), True
        for step in (1, -1):
            last, gap = masks[start], 0
            for k in range(start + step, count if step == 1 else -1, step):
                regions, hand = per_frame[k], held[k]
                carried = self.carried(regions, last) if last is not None and gap <= p.carry_gap else None
                mask, contact = carried, False
                if hand is not None:
                    carried_labels = np.unique(regions.labels[carried]) if carried is not None else np.zeros(0, int)
                    if carried is None or regions.held[carried_labels].any():
                        mask, contact = hand if carried is None else hand | carried, True
                    elif (
                        not regions.touching[carried_labels].any()
                        and hand.sum() >= 0.5 * carried.sum()
                        and not self.only_still(regions, hand)
                    ):
                        mask, contact = hand, True
                if mask is not None:
                    mask = self.without_still_parts(regions, mask)
                masks[k], in_contact[k] = mask, contact
                last, gap = (mask, 0) if mask is not None else (last, gap + 1)
        return masks, in_contact

    @staticmethod
    def camera_motion(frames: Frames, hands: HandTrack, depths: Iterator[np.ndarray]) -> CameraMotion:
        """The camera's motion from the scene away from the hand (the held object is one of RANSAC's
        outliers), on every ``scale``-th pixel of frames wider than ``ODOMETRY_WIDTH_PX``."""
        scale = max(1, round(frames.width / ODOMETRY_WIDTH_PX))
        shape = (len(range(0, frames.height, scale)), len(range(0, frames.width, scale)))
        margin = MOVING_MARGIN_PX * shape[1] / 640

        def hand_outline(k: int) -> np.ndarray:
            joints_px = hands.joints_px_at(k)
            return moving_region(shape, None, None if joints_px is None else joints_px / scale, margin)

        fx, fy, cx, cy = frames.intrinsics
        return rgbd_odometry(
            (np.ascontiguousarray(image[::scale, ::scale]) for image in frames.images),
            (depth[::scale, ::scale] for depth in depths),
            (hand_outline(k) for k in range(len(frames))),
            (fx / scale, fy / scale, cx / scale, cy / scale),
        )

    def segment(self, video: VideoItem, frames: Frames, hands: HandTrack) -> MaskTrack:
        import cv2

        from workers.seeding import video_rng

        p = self.params
        rng = video_rng(p.seed, video.video_id, "mask")
        hands = hands.bridged(p.hand_gap)
        colours = self.colours(video, frames, hands) if p.skin_colour else None
        images = frames.images
        per_frame: list[FrameRegions] = []
        grids: list[tuple[np.ndarray, np.ndarray]] = []
        stride = max(1, round(frames.width / STILL_GRID_PX))

        def depths_with_regions() -> Iterator[np.ndarray]:
            depths = captured_depths(video, frames, "stages.mask.backend")
            for k, depth in enumerate(progress.track(depths, len(frames))):
                per_frame.append(self.regions(depth, images[k], frames.intrinsics, self.joints(hands, k), colours, rng))
                if p.still_parts:
                    coarse = np.ascontiguousarray(images[k][::stride, ::stride])
                    grids.append((depth[::stride, ::stride].copy(), cv2.cvtColor(coarse, cv2.COLOR_RGB2LAB)))
                yield depth

        if p.still_parts:  # the camera's motion from the scene away from the hand (the object is RANSAC's outlier)
            motion = self.camera_motion(frames, hands, depths_with_regions())
            if motion.solved:
                self.mark_still(per_frame, grids, motion, stride, frames.intrinsics)
        else:
            for _ in depths_with_regions():
                pass
        masks, in_contact = self.track(per_frame)
        boxed = without_creep([None if m is None else BoxedMask(m) for m in masks], in_contact, p.carried_growth)
        return MaskTrack(
            [None if b is None else b.mask for b in boxed], mask_scores(boxed, in_contact, p.carried_weight)
        )
