"""The flow object cue: optical flow lifted by the point map sees turns that leave the cloud's shape unchanged,
is not pulled towards no motion by still background inside the mask, and hands over to ICP where it finds
too few correspondences."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from workers.compose.object_cue import GreyFrames, ObjectCueParams, object_rotations
from workers.geometry.camera import backproject
from workers.geometry.flow_rotation import FlowRotationParams, flow_relative_rotation
from workers.geometry.rotations import rotation_angle

INTRINSICS = (300.0, 300.0, 160.0, 120.0)
DEPTH_M = 0.5
CENTRE = (160.0, 120.0)


def texture(seed: int) -> np.ndarray:
    """(240, 320) uint8: smoothed noise, the kind of surface detail optical flow can follow."""
    noise = np.random.default_rng(seed).uniform(0, 255, (240, 320)).astype(np.float32)
    image = cv2.GaussianBlur(noise, (0, 0), 2.0)
    image = (image - image.min()) / (image.max() - image.min()) * 255
    return image.astype(np.uint8)


def turned(image: np.ndarray, degrees: float) -> np.ndarray:
    return cv2.warpAffine(image, cv2.getRotationMatrix2D(CENTRE, degrees, 1.0), (320, 240), flags=cv2.INTER_LINEAR)


def disc(radius_px: float) -> np.ndarray:
    ys, xs = np.mgrid[:240, :320]
    return (xs - CENTRE[0]) ** 2 + (ys - CENTRE[1]) ** 2 < radius_px**2


def camera_turn(degrees: float) -> np.ndarray:
    """The 3D rotation of a fronto-parallel surface that turns the image by ``degrees`` about the disc's centre
    (OpenCV's positive angle turns the picture counter-clockwise on screen, about the camera's -z axis)."""
    a = np.radians(degrees)
    return np.array([[np.cos(a), np.sin(a), 0.0], [-np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def disc_cloud(radius_px: float) -> np.ndarray:
    return backproject(np.full((240, 320), DEPTH_M), disc(radius_px), INTRINSICS)


def test_flow_sees_a_flat_disc_spin_that_icp_cannot():
    """A textured disc turning about its axis: its cloud is the same in both frames, so ICP sees no turn,
    while the texture's flow gives the turn to within a fraction of a degree."""
    before = texture(0)
    after = turned(before, 6.0)
    cloud = disc_cloud(50)
    flow = flow_relative_rotation(before, after, cloud, cloud, INTRINSICS)
    assert flow.rotation is not None and flow.fitness > 0.5
    assert np.degrees(rotation_angle(flow.rotation @ camera_turn(6.0).T)) < 0.5
    icp = object_rotations([cloud, cloud], [(0, 1)], ObjectCueParams(method="icp"))
    assert np.degrees(rotation_angle(icp.rotations[0])) < 1.0, "ICP sees nothing of the spin"


def test_still_background_inside_the_mask_does_not_pull_the_flow_turn_towards_zero():
    """A mask that leaks onto still background (a 3-pixel ring around the object, an eighth of the cloud) adds
    correspondences that do not move; the robust fit leaves most of them out where least squares averages
    them in."""
    object_texture, background = texture(1), texture(2)
    inside = disc(45)
    before = np.where(inside, object_texture, background)
    after = np.where(inside, turned(object_texture, 5.0), background)
    leaky = disc_cloud(48)

    def error_deg(params: FlowRotationParams) -> float:
        flow = flow_relative_rotation(before, after, leaky, leaky, INTRINSICS, params)
        assert flow.rotation is not None
        return float(np.degrees(rotation_angle(flow.rotation @ camera_turn(5.0).T)))

    assert error_deg(FlowRotationParams()) < 0.8
    assert error_deg(FlowRotationParams(kernel=1e6)) > 1.5, "least squares: pulled a third of the way to no turn"


def test_the_flow_cue_hands_over_to_icp_where_it_finds_too_few_correspondences_and_needs_the_frames():
    frames = [texture(3), turned(texture(3), 4.0)]
    grey = GreyFrames(lambda k: np.repeat(frames[k][..., None], 3, axis=2), INTRINSICS)
    cloud = disc_cloud(30)
    cues = object_rotations([cloud, cloud], [(0, 1)], ObjectCueParams(), grey=grey)
    assert cues.ok[0] and cues.from_flow[0]
    assert np.degrees(rotation_angle(cues.rotations[0] @ camera_turn(4.0).T)) < 0.5
    strict = ObjectCueParams(min_correspondences=len(cloud) + 1)
    fallback = object_rotations([cloud, cloud], [(0, 1)], strict, grey=grey)
    assert fallback.ok[0] and not fallback.from_flow[0], "ICP's cue, said so"
    with pytest.raises(ValueError, match="needs the video's frames"):
        object_rotations([cloud, cloud], [(0, 1)], ObjectCueParams())


def test_a_checkpoint_says_which_object_cue_it_was_trained_on_and_the_shipped_one_matches_the_default(tmp_path):
    import json

    from workers.compose.checkpoint import SHIPPED_CPU_CHECKPOINT, trained_object_cue

    (tmp_path / "config.json").write_text(json.dumps({"train": {"object_cue": {"max_points": 1500}}}))
    assert trained_object_cue(str(tmp_path)) == "icp", "recorded before the flow cue existed"
    assert trained_object_cue(SHIPPED_CPU_CHECKPOINT) == ObjectCueParams().method


def test_compose_warns_when_its_object_cue_is_not_the_one_its_checkpoint_was_trained_on(caplog):
    import logging

    from stages.compose import Compose, ComposeParams

    with caplog.at_level(logging.WARNING):
        Compose(ComposeParams()).setup()
    assert "object cue" not in caplog.text, "the shipped checkpoint matches the default cue"
    with caplog.at_level(logging.WARNING):
        Compose(ComposeParams(object_cue=ObjectCueParams(method="icp"))).setup()
    assert "trained on the flow object cue but object_cue.method is icp" in caplog.text
