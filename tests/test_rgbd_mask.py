"""The ``rgbd`` mask: captured depth and the hand's joints find the held object, with no learned weights."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from workers.backends.mask.boxed import BoxedMask
from workers.backends.mask.rgbd import (
    FINGER_BONES,
    Backend,
    FrameRegions,
    HandColours,
    Params,
    absorb_breaks,
    bone_distances,
    colour_bins,
    hand_rim,
    mask_scores,
    without_creep,
)
from workers.formats import decode_depth, decode_labels, decode_mask, encode_depth
from workers.geometry.camera import project
from workers.geometry.odometry import CameraMotion
from workers.tracks import HandTrack

from conftest import run_cli, write_config

INTRINSICS = (600.0, 600.0, 159.5, 119.5)
SHAPE = (240, 320)
SKIN, OBJECT, TABLE = (200, 150, 120), (40, 60, 200), (90, 160, 90)


def _hand(finger_z: float, finger_y: float, tip_x: float) -> tuple[np.ndarray, np.ndarray]:
    """A flat hand on the right of the scene's object: its five fingers point left (tips at ``tip_x``; the
    object's right face is at x = 0.025 m), thumb and index at height ``finger_y``, all at depth
    ``finger_z``; returns (joints_cam (21, 3), joints_px (21, 2))."""
    joints = np.zeros((21, 3))
    joints[0] = (tip_x + 0.13, finger_y, finger_z)
    for finger, base in enumerate((1, 5, 9, 13, 17)):
        y = finger_y + 0.02 * max(0, finger - 1)
        for j in range(4):
            joints[base + j] = (tip_x + 0.025 * (3 - j), y, finger_z)
    return joints, project(joints, INTRINSICS)


def _scene(finger_z: float, tip_x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Depth, RGB, the object's pixels: a wall at 1 m (the support plane), the object (a 5 cm square face
    at 0.6 m), a distractor of the same colour at 0.6 m on the left, and the hand at ``finger_z``
    (painted in front of what it covers when it is nearer than the object)."""
    depth = np.full(SHAPE, 1.0, np.float32)
    rgb = np.zeros((*SHAPE, 3), np.uint8)
    rgb[:] = TABLE
    ys, xs = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]]
    x_m, y_m = (xs - INTRINSICS[2]) / INTRINSICS[0], (ys - INTRINSICS[3]) / INTRINSICS[1]
    obj = (np.abs(x_m * 0.6) < 0.025) & (np.abs(y_m * 0.6) < 0.025)
    distractor = (np.abs(x_m * 0.6 + 0.1) < 0.015) & (np.abs(y_m * 0.6) < 0.015)
    for region in (obj, distractor):
        depth[region], rgb[region] = 0.6, OBJECT
    joints, pixels = _hand(finger_z, -0.012, tip_x)
    finger = np.zeros(SHAPE, bool)
    for base in (1, 5, 9, 13, 17):
        for a, b in ((base, base + 1), (base + 1, base + 2), (base + 2, base + 3)):
            t = np.clip(
                ((np.stack([xs, ys], -1) - pixels[a]) @ (pixels[b] - pixels[a])) / np.sum((pixels[b] - pixels[a]) ** 2),
                0,
                1,
            )
            gap = np.linalg.norm(np.stack([xs, ys], -1) - (pixels[a] + t[..., None] * (pixels[b] - pixels[a])), axis=-1)
            finger |= gap < INTRINSICS[0] * 0.008 / finger_z
    front = finger & (depth > finger_z)
    depth[front], rgb[front] = finger_z - 0.006, SKIN
    return depth, rgb, obj & ~front, joints


def _held(finger_z: float, tip_x: float = 0.035) -> tuple[np.ndarray | None, np.ndarray]:
    depth, rgb, visible_object, joints = _scene(finger_z, tip_x)
    pixels = project(joints, INTRINSICS)
    skin = np.full(400, colour_bins(np.array([[SKIN]], np.uint8))[0, 0])
    colours = HandColours.fit_from_bins(skin, np.full(400, colour_bins(np.array([[OBJECT]], np.uint8))[0, 0]))
    regions = Backend(Params()).regions(depth, rgb, INTRINSICS, (joints, pixels), colours, np.random.default_rng(0))
    return regions.held_mask(), visible_object


def test_the_object_touching_the_fingers_is_held_and_the_distractor_and_the_wall_are_not():
    held, visible_object = _held(finger_z=0.6)
    assert held is not None
    iou = (held & visible_object).sum() / (held | visible_object).sum()
    assert iou > 0.9, f"IoU {iou:.2f}"


def test_fingers_in_front_are_cut_out_and_fingers_behind_remove_nothing():
    in_front, visible = _held(finger_z=0.58, tip_x=-0.015)
    assert in_front is not None and not (in_front & ~visible).sum() > 0.05 * visible.sum()
    assert (in_front & visible).sum() > 0.9 * visible.sum()
    behind, whole = _held(finger_z=0.62, tip_x=-0.015)
    assert behind is not None and (behind & whole).sum() > 0.95 * whole.sum(), "a finger behind carved the object"


def test_the_hands_rim_is_found_and_an_object_between_or_beside_the_fingers_is_not():
    """Two fingers (removed hand pixels) at 0.50 m; a 1-pixel rim along the top one at its depth (blended
    colour that escaped the skin test); a 4-pixel sliver of the object between the fingers, 3 cm deeper; the
    object's face beside the lower finger, at the finger's depth over a long edge but 40 pixels wide."""
    depth = np.full((60, 80), 0.8, np.float32)
    hand = np.zeros(depth.shape, bool)
    hand[10:14, 10:70] = hand[18:22, 10:70] = True
    depth[hand] = 0.5
    labels = np.zeros(depth.shape, np.int32)
    labels[9, 10:70] = 1  # the rim
    labels[14:18, 10:70] = 2  # the sliver behind
    depth[14:18, 10:70] = 0.53
    labels[22:60, 10:70] = 3  # the face beside
    depth[22:60, 10:70] = 0.5
    depth[9, 10:70] = 0.505
    box = (slice(0, 60), slice(0, 80))
    rim = hand_rim(labels, np.bincount(labels.ravel(), minlength=4), depth, box, hand, share=0.9, radius=2)
    assert rim.tolist() == [False, True, False, False], "only the rim is the hand's"


def test_the_track_starts_on_the_moving_held_object_not_on_a_still_thing_the_hand_brushed():
    """On its way the hand brushes a still box (held in frames 0-5, judged still), then holds a small ball that
    moves (frames 6-11). The box's masks agree perfectly from frame to frame, the moving ball's less, but a thing
    that stayed put is not where the track starts: every frame's mask is the ball."""
    count, shape = 12, (40, 70)
    per_frame = []
    for k in range(count):
        labels = np.zeros(shape, np.int32)
        labels[5:25, 5:25] = 1
        labels[10:16, 35 + k // 2 : 41 + k // 2] = 2
        held = np.array([False, k < 6, k >= 6])
        sizes = np.bincount(labels.ravel(), minlength=3)
        per_frame.append(
            FrameRegions(
                labels, held, held.copy(), sizes, np.array([False, True, False]), np.array([False, False, True])
            )
        )
    masks, _ = Backend(Params()).track(per_frame)
    for k, mask in enumerate(masks):
        assert mask is not None and mask.any(), f"frame {k} lost the ball"
        assert not (mask & (per_frame[k].labels != 2)).any(), f"frame {k}'s mask left the ball"


def test_a_short_hand_gap_is_bridged_and_a_long_one_is_not():
    frames = 8
    detected = np.array([1, 0, 1, 0, 0, 0, 1, 1], bool)
    joints = np.where(detected[:, None, None], np.arange(frames, dtype=float)[:, None, None], np.nan) * np.ones(
        (1, 21, 3)
    )
    track = HandTrack(detected, joints[..., :2], joints, ["right"] * frames, detected.astype(float))
    bridged = track.bridged(max_gap=2)
    assert bridged.detected.tolist() == [True, True, True, False, False, False, True, True]
    assert np.allclose(bridged.joints_cam[1], 1.0) and bridged.score[1] == 0.0


def test_depth_beyond_the_unit_range_or_not_finite_is_no_depth():
    depth = np.array([[0.5, 6.5535, 65.535, np.nan, -1.0, np.inf]], np.float32)
    back = decode_depth(encode_depth(depth, 1e-4), 1e-4)
    assert back[0, 0] == pytest.approx(0.5, abs=1e-4)
    assert (back[0, 1:] == 0).all(), back


def _turning_scene(frames: int, camera_step_m: float, spin_rad: float) -> tuple[list, list]:
    """A camera sliding sideways past a wall at 1 m and two textured objects facing it at 0.6 m: a disc
    turning about its axis by ``spin_rad`` a frame (label 1: its depth never changes, only its texture
    moves) and a still square beside it (label 2); per frame the regions and the (depth, CIELAB) pair
    that ``mark_still`` compares."""
    import cv2

    ys, xs = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]]
    per_frame, grids = [], []
    for k in range(frames):
        x_m = (xs - INTRINSICS[2]) / INTRINSICS[0] * 0.6 + camera_step_m * k  # world x on the objects' plane
        y_m = (ys - INTRINSICS[3]) / INTRINSICS[1] * 0.6
        radius = np.hypot(x_m, y_m)
        labels = np.zeros(SHAPE, np.int32)
        labels[radius < 0.03] = 1
        labels[(np.abs(x_m + 0.1) < 0.03) & (np.abs(y_m) < 0.03)] = 2
        sector = np.floor((np.arctan2(y_m, x_m) - spin_rad * k) / (np.pi / 8)) + np.floor(radius / 0.006)
        square = np.floor(x_m / 0.006) + np.floor(y_m / 0.006)
        checker = np.where(labels == 1, sector, square) % 2
        rgb = np.where((labels > 0)[..., None], np.where(checker[..., None] == 1, OBJECT, SKIN), TABLE).astype(np.uint8)
        depth = np.where(labels > 0, 0.6, 1.0).astype(np.float32)
        per_frame.append(
            FrameRegions(labels, np.array([False, True, True]), np.ones(3, bool), np.bincount(labels.ravel()))
        )
        grids.append((depth, cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)))
    return per_frame, grids


def _motion(frames: int, step_m: float) -> CameraMotion:
    translations = np.zeros((frames, 3))
    translations[:, 0] = step_m * np.arange(frames)
    return CameraMotion(np.tile(np.eye(3), (frames, 1, 1)), translations, True, 1, 0.0)


def test_a_still_second_object_leaves_the_mask_once_the_cameras_motion_is_taken_out():
    """A finger passing a second object joins it to the mask; with the camera's motion known, the part that
    stayed put in the world while the other moved is dropped, and the object alone is kept. The object
    turns in place, so only its texture says that it moved."""
    frames = 48
    per_frame, grids = _turning_scene(frames, camera_step_m=0.002, spin_rad=0.15)
    backend = Backend(Params())
    backend.mark_still(per_frame, grids, _motion(frames, 0.002), 1, INTRINSICS)
    for k in (0, 24, 47):
        regions = per_frame[k]
        both = regions.labels > 0
        assert (backend.without_still_parts(regions, both) == (regions.labels == 1)).all(), f"frame {k}"
        assert backend.only_still(regions, regions.labels == 2) and not backend.only_still(regions, both)
    per_frame, grids = _turning_scene(frames, camera_step_m=0.002, spin_rad=0.15)
    backend.mark_still(per_frame, grids, _motion(frames, 0.0), 1, INTRINSICS)  # the camera taken as still
    regions = per_frame[24]
    assert (backend.without_still_parts(regions, regions.labels > 0) == (regions.labels > 0)).all()


def test_an_object_at_rest_with_nothing_moving_beside_it_keeps_its_mask():
    frames = 48
    per_frame, grids = _turning_scene(frames, camera_step_m=0.002, spin_rad=0.0)
    backend = Backend(Params())
    backend.mark_still(per_frame, grids, _motion(frames, 0.002), 1, INTRINSICS)
    regions = per_frame[24]
    assert regions.still is not None and regions.still[1:].all()
    assert (backend.without_still_parts(regions, regions.labels > 0) == (regions.labels > 0)).all()


def test_a_carried_mask_that_creeps_beyond_what_the_hand_held_is_dropped():
    """Three frames in contact hold a 10-pixel square; carried on without contact, one track keeps that size
    and one grows a pixel a frame (each frame agrees closely with the last) to seven times the held area:
    the creeping masks beyond three times it are dropped, the rest keep their masks and scores."""
    square = np.zeros((64, 64), bool)
    square[:10, :10] = True
    sides = list(range(10, 28))
    creeping = [BoxedMask(square)] * 3 + [
        BoxedMask(np.pad(np.ones((s, s), bool), ((0, 64 - s), (0, 64 - s)))) for s in sides
    ]
    steady = [BoxedMask(square)] * len(creeping)
    in_contact = np.arange(len(creeping)) < 3

    def dropped(masks: list[BoxedMask | None]) -> list[int]:
        return [k for k, mask in enumerate(masks) if mask is None]

    assert dropped(without_creep(steady, in_contact, 3.0)) == []
    kept = without_creep(creeping, in_contact, 3.0)
    assert dropped(kept) == [3 + i for i, s in enumerate(sides) if s * s > 300]
    assert all(a is b for a, b in zip(kept, creeping) if a is not None)
    assert mask_scores(creeping, in_contact, 0.7)[-1] >= 0.5  # without the rule: a confident mask
    scores = mask_scores(kept, in_contact, 0.7)
    assert np.allclose(scores[:3], 1.0) and (scores[dropped(kept)] == 0).all() and scores[3] == 0.7
    assert dropped(without_creep(creeping, in_contact, 0.0)) == []


@pytest.mark.slow
def test_rgbd_mask_follows_the_held_object_of_a_rendered_clip(tmp_path_factory, tmp_path):
    from workers.synth import SynthSpec, write_corpus

    corpus = tmp_path_factory.mktemp("rgbd_mask_clip")
    write_corpus(str(corpus), SynthSpec(videos=1, seed=7, frames=24, width=320, height=240))
    stages = {"decode": {}, "hands": {"backend": {"name": "synthetic"}}, "mask": {"backend": {"name": "rgbd"}}}
    run_cli("run", str(write_config(tmp_path / "run.yaml", corpus / "manifest.csv", stages)), check=True)
    masks = pq.read_table(next((tmp_path / "store" / "mask").rglob("masks.parquet")))
    truth = pq.read_table(next((corpus / "gt").iterdir()) / "masks.parquet").column("mask_png").to_pylist()
    ious = []
    for png, gt_png in zip(masks.column("mask_png").to_pylist(), truth):
        mask, object_pixels = decode_mask(png), decode_labels(gt_png) == 1
        ious.append(0.0 if mask is None else (mask & object_pixels).sum() / max(1, (mask | object_pixels).sum()))
    assert np.mean(ious) > 0.85, f"mean IoU {np.mean(ious):.2f} against the visible object"
    assert (masks.column("area_px").to_numpy() > 0).all(), "a frame lost its mask"
    # The score is the mask's agreement with its neighbours: where this short clip's object moves more than its
    # own size between frames (frames 12-14), a right mask (IoU 0.75) can score 0.
    scores = masks.column("score").to_numpy()
    assert scores.min() >= 0.0 and scores.max() <= 1.0 and np.median(scores) > 0.5


def test_rgbd_mask_without_depth_says_what_to_do(synth_corpus, tmp_path):
    from conftest import write_manifest

    video_id = sorted(p.name for p in (synth_corpus / "gt").iterdir())[0]
    manifest = write_manifest(
        tmp_path / "no_depth.csv",
        [{"uri": str(synth_corpus / "videos" / f"{video_id}.mp4"), "gt_uri": str(synth_corpus / "gt" / video_id)}],
    )
    stages = {"decode": {}, "hands": {"backend": {"name": "provided"}}, "mask": {"backend": {"name": "rgbd"}}}
    result = run_cli("run", str(write_config(tmp_path / "run.yaml", manifest, stages)), "--no-progress")
    assert result.returncode == 1
    assert f"FAILED mask {video_id} [no_depth]" in result.stdout and "stages.mask.backend" in result.stdout


def test_overlaps_counted_inside_the_boxes_and_breaks_absorbed_at_their_pixels_match_the_whole_frame():
    """The shortcuts the mask takes at 1280x720 give what the whole-frame arithmetic gives."""
    rng = np.random.default_rng(3)
    masks = [np.zeros((60, 80), bool) for _ in range(4)]
    masks[0][10:30, 5:40] = masks[1][20:50, 30:70] = masks[2][55:60, 0:3] = True
    masks[0] &= rng.random((60, 80)) < 0.8
    for a in masks:
        for b in masks:
            whole = (a & b).sum() / max(1, (a | b).sum())
            assert BoxedMask(a).iou(BoxedMask(b)) == pytest.approx(whole, abs=0)
    depth = rng.uniform(0.4, 0.6, (40, 50)).astype(np.float32)
    on_break = rng.random((40, 50)) < 0.3
    labels = np.where(on_break, 0, rng.integers(0, 4, (40, 50))).astype(np.int32)
    expected, before = labels.copy(), int((labels != 0).sum())
    limit = 0.01 + 0.02 * depth
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):  # each neighbour over the whole frame, in turn
        target = (slice(max(0, -dy), 40 - max(0, dy)), slice(max(0, -dx), 50 - max(0, dx)))
        source = (slice(max(0, dy), 40 - max(0, -dy)), slice(max(0, dx), 50 - max(0, -dx)))
        take = on_break[target] & (expected[target] == 0) & (expected[source] > 0)
        take &= np.abs(depth[source] - depth[target]) <= limit[target]
        expected[target][take] = expected[source][take]
    absorb_breaks(labels, depth, on_break, 0.01)
    assert (labels == expected).all() and (labels != 0).sum() > before, "some break pixels were absorbed"


def test_bone_distances_are_each_points_distance_to_the_nearest_bone_segment_within_reach():
    """The planar arithmetic of ``bone_distances`` against the distance to each segment, point by point."""
    rng = np.random.default_rng(8)
    points = (rng.normal(size=(3, 30, 40)) * 0.04 + np.array([0.0, 0.0, 0.5])[:, None, None]).astype(np.float32)
    joints = rng.normal(size=(24, 3)) * 0.03 + [0.0, 0.0, 0.5]
    joints_px = rng.uniform(0, 40, size=(24, 2))
    reach = 6.0
    expected = np.full((30, 40), np.inf)
    for a, b in FINGER_BONES:
        low = np.maximum(np.floor(np.minimum(joints_px[a], joints_px[b]) - reach), 0)
        high = np.ceil(np.maximum(joints_px[a], joints_px[b]) + reach) + 1
        for y in range(30):
            for x in range(40):
                if low[0] <= x < high[0] and low[1] <= y < high[1]:
                    axis, offset = joints[b] - joints[a], points[:, y, x] - joints[a]
                    t = np.clip(offset @ axis / (axis @ axis), 0, 1)
                    expected[y, x] = min(expected[y, x], np.linalg.norm(offset - t * axis))
    found = bone_distances(points, joints, joints_px, FINGER_BONES, reach)
    assert np.isfinite(found).sum() == np.isfinite(expected).sum() > 300
    assert found == pytest.approx(expected, abs=1e-6)
