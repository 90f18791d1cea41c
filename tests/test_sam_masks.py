"""The SAM 3 and SAM 2 mask backends on tiny randomly initialised models of the real architectures,
saved with save_pretrained and run through the same transformers loading and video-inference path a
real checkpoint takes; and their own logic (object phrase, choosing the instance nearest the hand)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from workers.backends.mask.sam3 import nearest_track
from workers.formats import MASKS_SCHEMA, decode_mask
from workers.prompts import object_phrase

from conftest import run_cli, write_config

pytestmark = [pytest.mark.slow]


def byte_level_vocab() -> dict[str, int]:
    """A CLIP tokenizer vocabulary with only the byte-level characters (no merges): enough to tokenise any text."""
    printable = (
        list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    )
    codes, extra = printable[:], 0
    for byte in range(256):
        if byte not in printable:
            codes.append(256 + extra)
            extra += 1
    chars = [chr(c) for c in codes]
    vocab = {c: i for i, c in enumerate(chars)} | {c + "</w>": 256 + i for i, c in enumerate(chars)}
    return vocab | {"<|startoftext|>": 512, "<|endoftext|>": 513}


def tiny_tracker(size: int, vision: dict | None = None) -> dict:
    grid = size // 16 if vision is None else size // 14
    return dict(
        image_size=size,
        memory_attention_num_layers=1,
        memory_attention_feed_forward_hidden_size=64,
        memory_attention_rope_feat_sizes=[grid, grid],
        memory_fuser_intermediate_dim=64,
        num_maskmem=3,
        prompt_encoder_config={"image_size": size},
        **({"vision_config": vision} if vision else {}),
    )


def tiny_sam3(folder, size: int = 112):
    """SAM 3 video (detector + tracker) with every detection kept, so a random model yields instances."""
    import torch
    from transformers import CLIPTokenizer, Sam3ImageProcessor, Sam3VideoConfig, Sam3VideoModel, Sam3VideoProcessor
    from transformers.models.sam2_video import Sam2VideoVideoProcessor

    torch.manual_seed(0)
    grid = size // 14
    vit = dict(
        model_type="sam3_vit_model",
        hidden_size=32,
        intermediate_size=64,
        num_hidden_layers=2,
        num_attention_heads=2,
        image_size=size,
        patch_size=14,
        window_size=4,
        global_attn_indexes=[1],
        pretrain_image_size=size,
    )
    features = [[grid * 4] * 2, [grid * 2] * 2, [grid] * 2]
    text = dict(
        model_type="clip_text_model",
        vocab_size=520,
        bos_token_id=512,
        eos_token_id=513,
        pad_token_id=513,
        hidden_size=32,
        intermediate_size=64,
        projection_dim=32,
        num_hidden_layers=1,
        num_attention_heads=2,
        max_position_embeddings=32,
    )
    small = dict(num_layers=1, intermediate_size=64)
    detector = dict(
        vision_config=dict(backbone_config=vit, backbone_feature_sizes=features),
        text_config=text,
        geometry_encoder_config=small,
        detr_encoder_config=small,
        detr_decoder_config={**small, "num_queries": 4},
    )
    tracker = tiny_tracker(
        size, dict(model_type="sam3_vision_model", backbone_config=vit, backbone_feature_sizes=features)
    )
    config = Sam3VideoConfig(
        detector_config=detector,
        tracker_config=tracker,
        low_res_mask_size=grid * 4,
        hotstart_delay=0,
        score_threshold_detection=0.0,
        new_det_thresh=0.0,
        det_nms_thresh=0.5,
    )
    Sam3VideoModel(config).save_pretrained(folder)
    processor = Sam3VideoProcessor(
        image_processor=Sam3ImageProcessor(size={"height": size, "width": size}),
        video_processor=Sam2VideoVideoProcessor(size={"height": size, "width": size}),
        tokenizer=CLIPTokenizer(vocab=byte_level_vocab(), merges=[]),
    )
    processor.save_pretrained(folder)
    return folder


def tiny_sam2(folder, size: int = 128):
    import torch
    from transformers import (
        Sam2HieraDetConfig,
        Sam2ImageProcessor,
        Sam2VideoConfig,
        Sam2VideoModel,
        Sam2VideoProcessor,
        Sam2VideoVideoProcessor,
        Sam2VisionConfig,
    )

    torch.manual_seed(0)
    backbone = Sam2HieraDetConfig(
        hidden_size=12,
        embed_dim_per_stage=[12, 24, 48, 96],
        num_attention_heads_per_stage=[1, 2, 4, 8],
        blocks_per_stage=[1, 1, 2, 1],
        global_attention_blocks=[3],
        window_size_per_stage=[8, 4, 4, 4],
        image_size=[size, size],
    )
    vision = Sam2VisionConfig(
        backbone_config=backbone,
        backbone_channel_list=[96, 48, 24, 12],
        fpn_hidden_size=256,
        backbone_feature_sizes=[[size // 4] * 2, [size // 8] * 2, [size // 16] * 2],
    )
    Sam2VideoModel(Sam2VideoConfig(vision_config=vision, **tiny_tracker(size))).save_pretrained(folder)
    Sam2VideoProcessor(
        image_processor=Sam2ImageProcessor(size={"height": size, "width": size}),
        video_processor=Sam2VideoVideoProcessor(size={"height": size, "width": size}),
    ).save_pretrained(folder)
    return folder


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    from workers.synth import SynthSpec, write_corpus

    out = tmp_path_factory.mktemp("sam_clip")
    write_corpus(str(out), SynthSpec(videos=1, seed=0, frames=8, width=320, height=240))
    return out


def test_object_phrase_is_the_words_after_the_last_article():
    assert object_phrase("pick up the red mug") == "red mug"
    assert object_phrase("Put a can on the shelf.") == "shelf"
    assert object_phrase("drill") == "drill"
    assert object_phrase("  ") is None and object_phrase(None) is None


def test_the_track_nearest_the_hand_is_chosen_over_frames_seen_with_it():
    nan = np.nan
    hand = np.array([[10.0, 10.0], [12.0, 10.0], [nan, nan], [16.0, 10.0]])
    centroids = {
        7: np.array(
            [[40.0, 10.0], [42.0, 10.0], [1.0, 1.0], [46.0, 10.0]]
        ),  # far, although near "the hand" where none was seen
        3: np.array(
            [[nan, nan], [14.0, 10.0], [90.0, 90.0], [18.0, 10.0]]
        ),  # 2 px off on the frames it shares with the hand
        5: np.array([[nan, nan], [nan, nan], [11.0, 10.0], [nan, nan]]),  # never seen with the hand
    }
    scores = {7: np.full(4, 0.9), 3: np.full(4, 0.2), 5: np.full(4, 0.99)}
    assert nearest_track(centroids, hand, scores) == 3
    no_hand = np.full((4, 2), np.nan)
    assert nearest_track(centroids, no_hand, scores) == 5, "without a hand, the most confident track"
    assert nearest_track({}, hand, {}) is None


def test_sam3_backend_segments_the_prompted_object_and_keeps_the_track_nearest_the_hand(clip, tmp_path):
    from pipeline.config import load_config
    from pipeline.plan import Plan
    from stages.decode import FRAMES, VIDEO, read_frames
    from stages.hands import HANDS, read_hands
    from workers.backends.mask.sam3 import Backend, Params, mask_centroid
    from workers.geometry.hand import grasp_centre

    model = tiny_sam3(tmp_path / "sam3-tiny")
    stages = {
        "decode": {},
        "hands": {},
        "mask": {"min_area_px": 0, "backend": {"name": "sam3", "model": str(model), "device": "cpu"}},
    }
    config = write_config(tmp_path / "run.yaml", clip / "manifest.csv", stages)
    run_cli("run", str(config), check=True)
    table = pq.read_table(next((tmp_path / "store" / "mask").rglob("masks.parquet")))
    assert table.schema.equals(MASKS_SCHEMA) and len(table) == 8
    masks = [decode_mask(png) for png in table.column("mask_png").to_pylist()]
    assert any(m is not None for m in masks)
    assert all(m.shape == (240, 320) for m in masks if m is not None), "masks at the decoded frame size"
    scores = table.column("score").to_numpy()
    assert ((scores >= 0) & (scores <= 1)).all()

    plan = Plan(load_config(str(config)))
    video = plan.videos[0]
    reader = plan.finished_inputs(video, (FRAMES, VIDEO, HANDS), "the test")
    images = read_frames(reader).images
    backend = Backend(Params(model=str(model), device="cpu"))
    packed, _, centroids = backend.tracks(images, object_phrase(video.prompt))
    assert len(packed) > 1, "the random detector proposes several instances to choose from"
    hands = read_hands(reader)
    hand = np.array(
        [grasp_centre(j) if (j := hands.joints_px_at(k)) is not None else [np.nan, np.nan] for k in range(len(images))]
    )
    unpack = lambda bits: np.unpackbits(bits, count=240 * 320).reshape(240, 320).astype(bool)
    distance = {
        t: np.nanmedian([np.linalg.norm(mask_centroid(unpack(m)) - hand[k]) for k, m in enumerate(ms) if m is not None])
        for t, ms in packed.items()
    }
    nearest = min(distance, key=distance.get)
    for track, masks_of_track in packed.items():
        expected_centroids = np.array(
            [mask_centroid(unpack(m)) if m is not None else [np.nan, np.nan] for m in masks_of_track]
        )
        assert np.allclose(centroids[track], expected_centroids, equal_nan=True)
    expected = [unpack(m) if m is not None else None for m in packed[nearest]]
    for written, wanted in zip(masks, expected):
        assert (written is None and (wanted is None or not wanted.any())) or np.array_equal(written, wanted)

    import pandas as pd

    unnamed = clip / "no_prompt.csv"
    pd.read_csv(clip / "manifest.csv").assign(prompt="").to_csv(unnamed, index=False)
    config = write_config(tmp_path / "no_prompt.yaml", unnamed, stages, store=tmp_path / "no_prompt")
    assert run_cli("run", str(config)).returncode == 1
    status = run_cli("status", str(config)).stdout
    assert "[no_prompt]" in status and "stages.mask.backend.text" in status, status
    assert len(list((tmp_path / "no_prompt" / "decode").rglob("_COMPLETE.json"))) == 1, "decode stays finished"


def test_sam2_backend_prompts_at_the_hand_and_propagates_both_ways(clip, tmp_path):
    from workers.backends.mask.sam2 import Backend, Params

    model = tiny_sam2(tmp_path / "sam2-tiny")
    backend = Backend(Params(model=str(model), device="cpu"))
    images = list(np.random.default_rng(0).integers(0, 255, (6, 60, 80, 3), dtype=np.uint8))
    results = backend.propagate(images, 3, np.array([[40.0, 30.0], [10.0, 50.0]]), [1, 0])
    assert len(results) == 6
    assert all(0 < score < 1 for _, score in results), "every frame before and after the prompt frame was reached"
    assert all((mask is None) == (score < 0.5) for mask, score in results)
    assert all(mask.shape == (60, 80) and mask.dtype == bool for mask, _ in results if mask is not None)

    stages = {"decode": {}, "hands": {}, "mask": {"backend": {"name": "sam2", "model": str(model), "device": "cpu"}}}
    config = write_config(tmp_path / "run.yaml", clip / "manifest.csv", stages)
    run_cli("run", str(config), check=True)
    table = pq.read_table(next((tmp_path / "store" / "mask").rglob("masks.parquet")))
    assert table.schema.equals(MASKS_SCHEMA) and len(table) == 8


def test_sam_backends_name_the_config_key_when_the_checkpoint_is_missing(clip, tmp_path):
    for name in ("sam3", "sam2"):
        stages = {
            "decode": {},
            "hands": {"backend": {"name": "synthetic"}},
            "mask": {"backend": {"name": name, "model": str(tmp_path / "missing"), "device": "cpu"}},
        }
        config = write_config(tmp_path / f"{name}.yaml", clip / "manifest.csv", stages, store=tmp_path / name)
        assert run_cli("run", str(config)).returncode == 1
        status = run_cli("status", str(config)).stdout
        assert "no_checkpoint" in status and "stages.mask.backend.model" in status, status
        assert "no such file or directory" in status, "a path that does not exist is said to be missing"
