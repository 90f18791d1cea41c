"""decode: frame counts, subsampling, timestamps, sizes, rotation and intrinsics on clips written here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.config import load_config
from pipeline.executor import InProcessExecutor
from pipeline.plan import Plan
from pipeline.stage import Inputs
from stages.decode import FRAMES, VIDEO, output_size, read_frames, subsample_indices

from conftest import write_config, write_manifest
from helpers.media import set_display_rotation, write_clip


def decode_one(tmp_path, clip, decode_params=None, **manifest_fields):
    manifest = write_manifest(tmp_path / "manifest.csv", [{"uri": str(clip), "video_id": "v", **manifest_fields}])
    config = write_config(tmp_path / "run.yaml", manifest, {"decode": decode_params or {}})
    loaded = load_config(str(config))
    summary = InProcessExecutor(loaded, progress=False).run()
    assert not summary.failures, summary.failures
    plan = Plan(loaded)
    spec = plan.graph.by_name["decode"]
    out = plan.artifacts(plan.video_slot(spec, plan.videos[0], {}))
    return (
        out.read_table(FRAMES).to_pydict(),
        out.read_table(VIDEO).to_pylist()[0],
        Inputs({"decode": out}, (FRAMES, VIDEO)),
    )


def test_subsample_indices():
    assert subsample_indices(5, 10).tolist() == [0, 1, 2, 3, 4]
    assert subsample_indices(10, 4).tolist() == [0, 3, 6, 9]
    assert subsample_indices(301, 300)[[0, -1]].tolist() == [0, 300]
    picked = subsample_indices(1000, 300)
    assert len(picked) == len(set(picked.tolist())) == 300
    assert np.all(np.diff(picked) >= 3) and np.all(np.diff(picked) <= 4)


def test_output_size():
    assert output_size(1920, 1080, 640) == (640, 360)
    assert output_size(1080, 1920, 640) == (360, 640)
    assert output_size(320, 240, 640) == (320, 240), "never upscales"
    assert output_size(1920, 1080, 0) == (1920, 1080)


def test_all_frames_kept_with_timestamps_and_sizes(tmp_path):
    clip = write_clip(tmp_path / "c.mp4", frames=12, width=64, height=48, fps=25)
    frames, meta, out = decode_one(tmp_path, clip)
    assert frames["frame_index"] == list(range(12))
    assert frames["source_frame_index"] == list(range(12))
    assert frames["timestamp_s"] == pytest.approx([i / 25 for i in range(12)], abs=1e-6)
    assert (meta["width"], meta["height"], meta["num_frames"], meta["num_source_frames"]) == (64, 48, 12, 12)
    assert meta["source_fps"] == pytest.approx(25) and meta["duration_s"] == pytest.approx(12 / 25)
    images = read_frames(out).images
    assert images[0].shape == (48, 64, 3)
    brightness = [float(img[30:, 30:].mean()) for img in images]
    assert brightness == pytest.approx([(i * 7) % 200 + 20 for i in range(12)], abs=4), "frames in source order"


def test_long_clip_is_subsampled_uniformly(tmp_path):
    clip = write_clip(tmp_path / "c.mp4", frames=30, fps=10)
    frames, meta, out = decode_one(tmp_path, clip, {"max_frames": 7})
    expected = subsample_indices(30, 7).tolist()
    assert frames["source_frame_index"] == expected == [0, 5, 10, 14, 19, 24, 29]
    assert frames["frame_index"] == list(range(7))
    assert frames["timestamp_s"] == pytest.approx([i / 10 for i in expected], abs=1e-6)
    assert (meta["num_frames"], meta["num_source_frames"]) == (7, 30)
    brightness = [float(img[30:, 30:].mean()) for img in read_frames(out).images]
    assert brightness == pytest.approx([(i * 7) % 200 + 20 for i in expected], abs=4), "the right frames were kept"


def test_implausible_manifest_intrinsics_are_refused(tmp_path):
    clip = write_clip(tmp_path / "c.mp4", frames=3, width=128, height=96)
    manifest = write_manifest(
        tmp_path / "manifest.csv", [{"uri": str(clip), "video_id": "v", "fx": 1e12, "fy": 1e12, "cx": 1e9, "cy": 47.5}]
    )
    config = write_config(tmp_path / "run.yaml", manifest, {"decode": {}})
    summary = InProcessExecutor(load_config(str(config)), progress=False).run()
    [failure] = summary.failures
    assert (
        failure.code == "implausible_intrinsics"
        and "fx 1e+12 px is not within 0.05-50 times the width" in failure.message
    )
    assert (
        "cx 1e+09 px lies far outside the image" in failure.message and "leave fx, fy, cx, cy empty" in failure.message
    )


def test_resize_scales_manifest_intrinsics(tmp_path):
    clip = write_clip(tmp_path / "c.mp4", frames=3, width=128, height=96)
    _, meta, out = decode_one(tmp_path, clip, {"long_side": 64}, fx=100.0, fy=110.0, cx=63.5, cy=47.5)
    assert (meta["width"], meta["height"], meta["source_width"], meta["source_height"]) == (64, 48, 128, 96)
    assert meta["intrinsics_source"] == "manifest"
    assert (meta["fx"], meta["fy"]) == pytest.approx((50.0, 55.0))
    assert (meta["cx"], meta["cy"]) == pytest.approx((31.5, 23.5)), "principal point stays at the centre pixel"
    assert read_frames(out).image(0).shape == (48, 64, 3)


def test_default_intrinsics_from_field_of_view(tmp_path):
    clip = write_clip(tmp_path / "c.mp4", frames=2, width=64, height=48)
    _, meta, _ = decode_one(tmp_path, clip, {"default_hfov_deg": 90.0})
    assert meta["intrinsics_source"] == "default_hfov"
    assert meta["fx"] == pytest.approx(32.0) and meta["fy"] == pytest.approx(32.0)
    assert (meta["cx"], meta["cy"]) == pytest.approx((31.5, 23.5))


def test_manifest_fps_overrides_container_timing(tmp_path):
    clip = write_clip(tmp_path / "c.mp4", frames=4, fps=25)
    frames, meta, _ = decode_one(tmp_path, clip, fps=50.0)
    assert meta["source_fps"] == 50.0
    assert frames["timestamp_s"] == pytest.approx([0, 0.02, 0.04, 0.06])


@pytest.mark.parametrize("clockwise", [90, 180, 270])
def test_rotation_metadata_gives_upright_frames(tmp_path, clockwise):
    clip = write_clip(tmp_path / "c.mp4", frames=3, width=64, height=48)
    set_display_rotation(clip, clockwise)
    _, meta, out = decode_one(tmp_path, clip)
    image = read_frames(out).image(0)
    swapped = clockwise in (90, 270)
    assert (meta["width"], meta["height"]) == ((48, 64) if swapped else (64, 48))
    assert image.shape[:2] == (meta["height"], meta["width"])
    assert meta["rotation_deg"] == (-clockwise) % 360
    w = image.shape[1]
    corners = {"tl": image[:4, :4], "tr": image[:4, -4:], "br": image[-4:, -4:], "bl": image[-4:, :4]}
    bright = {name: float(c.mean()) > 200 for name, c in corners.items()}
    expected = {90: "tr", 180: "br", 270: "bl"}[clockwise]
    assert [n for n, b in bright.items() if b] == [expected], (
        "the source's top-left marker moved as the display rotates"
    )
    assert math.isclose(meta["cx"], (w - 1) / 2)
