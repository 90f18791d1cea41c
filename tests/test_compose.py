"""ComPose: the network in both presets, the losses, checkpoints, training with resume, and the stage."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
import yaml
from scipy.spatial.transform import Rotation

from workers.compose.checkpoint import CheckpointError, load_model, resolve_checkpoint, save_checkpoint
from workers.compose.fusion import fuse_rotations, hand_rotations, translations
from workers.compose.losses import PAIRS_ABC, compose_loss, geodesic
from workers.compose.network import ComPoseConfig, ComPoseNet

from conftest import PERCEPTION_STAGES, run_cli, write_config


def window_batch(config: ComPoseConfig, batch: int = 2, frames: int = 3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    s = config.crop_size
    return {
        "images": torch.randint(0, 256, (batch, frames, s, s, 3), dtype=torch.uint8, generator=g),
        "masks": (torch.rand(batch, frames, s, s, generator=g) > 0.5).float(),
        "offsets": torch.tensor([[0.0, 2.0, 3.0]]).expand(batch, frames),
        "joints_uv": torch.rand(batch, frames, 21, 2, generator=g) * 2 - 1,
        "joints_cam": torch.rand(batch, frames, 21, 3, generator=g, dtype=torch.float64) * 0.1
        + torch.tensor([0.0, 0.0, 0.5], dtype=torch.float64),
        "centroid": torch.rand(batch, frames, 3, generator=g, dtype=torch.float64) * 0.1
        + torch.tensor([0.0, 0.0, 0.5], dtype=torch.float64),
        "scene": torch.cat(
            [
                torch.randn(batch, frames, config.cloud_points + 21, 3, generator=g),
                torch.ones(batch, frames, config.cloud_points + 21, 2),
            ],
            dim=-1,
        ),
    }


def check_outputs(weights, alpha, delta, batch, pairs, frames):
    assert weights.shape == (batch, pairs, 21) and alpha.shape == (batch, pairs) and delta.shape == (batch, frames, 3)
    assert weights.dtype == torch.float32
    assert torch.allclose(weights.sum(-1), torch.ones(batch, pairs), atol=1e-5)
    assert ((alpha > 0) & (alpha < 1)).all()


def test_cpu_preset_shapes_and_untrained_start():
    torch.manual_seed(0)
    config = ComPoseConfig.preset_config("cpu")
    model = ComPoseNet(config)
    weights, alpha, delta = model(**window_batch(config), pairs=PAIRS_ABC)
    check_outputs(weights, alpha, delta, 2, 3, 3)
    assert torch.allclose(weights, torch.full_like(weights, 1 / 21)) and torch.allclose(
        alpha, torch.full_like(alpha, 0.5)
    )
    assert torch.count_nonzero(delta) == 0


def test_paper_preset_runs_a_saved_random_dinov2_and_keeps_it_out_of_the_checkpoint(tmp_path):
    from helpers.models import save_tiny_dinov2

    backbone_dir = save_tiny_dinov2(tmp_path / "dinov2-tiny")
    config = ComPoseConfig.preset_config("paper", backbone_id=str(backbone_dir), attention_pairs=1, joint_blocks=1)
    model = ComPoseNet(config)
    assert config.tokens_per_frame == 256 and config.dim == 384
    weights, alpha, delta = model(**window_batch(config, batch=1), pairs=PAIRS_ABC)
    check_outputs(weights, alpha, delta, 1, 3, 3)
    assert not any(p.requires_grad for p in model.backbone.parameters())

    save_checkpoint(str(tmp_path / "ckpt"), model)
    from safetensors import safe_open

    with safe_open(str(tmp_path / "ckpt" / "model.safetensors"), "pt") as f:
        names = list(f.keys())
    assert names and not any(n.startswith("backbone.") for n in names)
    reloaded = load_model(str(tmp_path / "ckpt"), "stages.compose.checkpoint")
    batch = window_batch(config, batch=1, seed=1)
    for a, b in zip(model.eval()(**batch, pairs=PAIRS_ABC), reloaded(**batch, pairs=PAIRS_ABC)):
        assert torch.equal(a, b)

    # frozen features cached as float16 (what training keeps per frame) give the same outputs as the crops
    features = model.backbone_features(batch["images"].reshape(-1, 224, 224, 3)).half().reshape(1, 3, 256, 384)
    with torch.no_grad():
        cached = model(**{**batch, "images": None}, pairs=PAIRS_ABC, features=features)
        for a, b in zip(model(**batch, pairs=PAIRS_ABC), cached):
            assert torch.allclose(a, b, atol=2e-3), (a, b)
    with pytest.raises(ValueError, match="needs the crops or their backbone features"):
        model.encode_frames(None, batch["masks"].reshape(-1, 224, 224))


def test_missing_checkpoints_name_the_config_key(tmp_path, monkeypatch):
    with pytest.raises(CheckpointError, match=r"stages\.compose\.checkpoint: .*does not exist"):
        resolve_checkpoint(str(tmp_path / "nowhere"), "stages.compose.checkpoint")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match=r"has no model\.safetensors"):
        resolve_checkpoint(str(tmp_path / "empty"), "stages.compose.checkpoint")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(CheckpointError, match=r"stages\.compose\.checkpoint: cannot fetch .*from the hub"):
        resolve_checkpoint("someone/compose-cpu", "stages.compose.checkpoint")


def random_rotations(count: int, seed: int, scale: float = 0.3) -> torch.Tensor:
    return torch.from_numpy(
        Rotation.from_rotvec(np.random.default_rng(seed).normal(scale=scale, size=(count, 3))).as_matrix()
    )


def test_the_drift_loss_sees_a_bias_accumulate_where_per_pair_terms_see_it_once():
    from workers.compose.losses import drift_loss

    steps_gt = torch.from_numpy(
        Rotation.from_rotvec(np.random.default_rng(3).normal(scale=0.05, size=(10, 3))).as_matrix()
    )[None]
    assert float(drift_loss(steps_gt, steps_gt)) < 1e-6
    bias = torch.from_numpy(Rotation.from_euler("z", 1.0, degrees=True).as_matrix())
    biased = torch.stack([bias @ steps_gt[0, k] for k in range(10)])[None]
    assert np.degrees(float(drift_loss(biased, steps_gt))) == pytest.approx(5.5, abs=0.3), "mean of 1..10 degrees"


def test_losses_vanish_on_exact_consistent_predictions_and_not_otherwise():
    r_a, r_b, r_c = (random_rotations(4, s) for s in (1, 2, 3))
    rel = lambda x, y: y @ x.transpose(-1, -2)
    r_gt = torch.stack([rel(r_a, r_b), rel(r_b, r_c), rel(r_a, r_c)], dim=1)
    t = torch.tensor([0.0, 0.0, 0.5], dtype=torch.float64) + torch.arange(3, dtype=torch.float64)[
        None, :, None
    ] * 0.01 * torch.ones(4, 3, 3, dtype=torch.float64)
    gaps = torch.tensor([[1, 1]] * 4)
    spread = torch.full((4, 3), 0.05, dtype=torch.float64)
    total, terms = compose_loss(r_gt, r_gt, t, t, torch.zeros(4, 3, 3, dtype=torch.float64), spread, gaps)
    assert float(total) < 1e-5 and all(float(v) < 1e-5 for v in terms.values())

    tilted = r_gt.clone()
    tilted[:, 2] = torch.from_numpy(Rotation.from_euler("z", 10, degrees=True).as_matrix()) @ tilted[:, 2]
    _, terms = compose_loss(tilted, r_gt, t, t, torch.zeros(4, 3, 3, dtype=torch.float64), spread, gaps)
    assert np.degrees(float(terms["cons"])) == pytest.approx(10.0, abs=0.01)
    assert np.degrees(float(terms["rot"])) == pytest.approx(10.0, abs=0.01)

    accelerating = t.clone()
    accelerating[:, 2, 0] += 0.02
    delta = torch.zeros(4, 3, 3, dtype=torch.float64)
    delta[:, :, 1] = 0.035  # 0.01 beyond half the spread
    _, terms = compose_loss(r_gt, r_gt, accelerating, accelerating, delta, spread, gaps)
    assert float(terms["smooth"]) == pytest.approx(0.02) and float(terms["bound"]) == pytest.approx(3 * 0.01**2)
    assert float(terms["trans"]) == 0.0  # the same translation, projected


def test_the_scene_is_object_centred_in_units_of_the_spread_and_flags_what_is_missing():
    from workers.compose.inference import scene_points
    from workers.compose.inputs import VideoInputs, object_clouds
    from workers.compose.object_cue import GreyFrames

    rng = np.random.default_rng(0)
    centroid = np.array([[0.1, 0.0, 0.6], [0.0, 0.1, 0.5], [np.nan, np.nan, np.nan]])
    spread = np.array([0.05, 0.04, 0.0])
    obj_ok, hand_ok = np.array([True, True, False]), np.array([True, False, True])
    points = [centroid[0] + rng.normal(0, 0.05, (300, 3)), centroid[1] + rng.normal(0, 0.04, (20, 3)), np.zeros((0, 3))]
    joints = rng.normal(0, 0.03, (3, 21, 3)) + [0.1, 0.0, 0.6]
    cloud = object_clouds(points, centroid, spread, obj_ok, 64)
    assert cloud.shape == (3, 64, 3) and not cloud[2].any()
    assert np.allclose(cloud[0].std(axis=0), 1.0, atol=0.25), "in units of the spread"
    assert {tuple(p) for p in cloud[1]} <= {
        tuple(p) for p in ((points[1] - centroid[1]) / spread[1]).astype(np.float32)
    }
    inputs = VideoInputs(
        frame_index=np.arange(3),
        source_frame_index=np.arange(3),
        timestamp_s=np.arange(3) / 30.0,
        crops=np.zeros((3, 8, 8, 3), np.uint8),
        mask_crops=np.zeros((3, 8, 8), np.float32),
        mask_area=np.zeros(3),
        joints_px=np.zeros((3, 21, 2)),
        joints_uv=np.zeros((3, 21, 2)),
        joints_cam=np.where(hand_ok[:, None, None], joints, 0.0),
        hand_ok=hand_ok,
        centroid=centroid,
        spread=spread,
        obj_ok=obj_ok,
        points=points,
        object_cloud=cloud,
        intrinsics=(100.0, 100.0, 4.0, 4.0),
        width=8,
        height=8,
        grey=GreyFrames(lambda k: np.zeros((8, 8, 3), np.uint8), (100.0, 100.0, 4.0, 4.0)),
        support_plane=np.full((3, 4), np.nan),
        camera_rotations=np.tile(np.eye(3), (3, 1, 1)),
        camera_translations=np.zeros((3, 3)),
    )
    scene = scene_points(inputs, np.array([[0, 1, 2]]))[0]
    assert scene.shape == (3, 64 + 21, 5) and scene.dtype == np.float32
    assert np.allclose(scene[0, 64:, :3], (joints[0] - centroid[0]) / spread[0], atol=1e-6)
    assert (scene[0, :64, 3:] == [1, 0]).all() and (scene[0, 64:, 3:] == [0, 1]).all()
    assert not scene[1, 64:].any() and (scene[1, :64, 3] == 1).all(), "no hand: zero rows, the object kept"
    assert not scene[2].any(), "no object: nothing to centre on"


def test_model_is_the_best_validation_epoch_or_the_last(tmp_path):
    from safetensors.torch import load_file

    from workers.compose.train_config import TrainConfig
    from workers.compose.training import _publish_model

    torch.manual_seed(0)
    model = ComPoseNet(ComPoseConfig.preset_config("cpu", attention_pairs=1, joint_blocks=1))
    config = TrainConfig(run="run.yaml", out=str(tmp_path))
    for name, epoch, value in (("best", 2, 1.0), ("last", 3, 2.0)):
        with torch.no_grad():
            model.alpha_head[-1].bias.fill_(value)
        save_checkpoint(
            str(tmp_path / name), model, {"train": config.model_dump(), "epoch": epoch, "metrics": {"val_loss": value}}
        )
    for select, epoch, value in (("val_loss", 2, 1.0), ("last", 3, 2.0)):
        _publish_model(
            config.model_copy(update={"select": select}), model, str(tmp_path / "last"), str(tmp_path / "best")
        )
        info = json.loads((tmp_path / "model" / "config.json").read_text())
        assert (
            info["epoch"] == epoch
            and float(load_file(str(tmp_path / "model" / "model.safetensors"))["alpha_head.2.bias"]) == value
        )


def test_geometric_outputs_follow_the_cues():
    joints = torch.rand(1, 2, 21, 3, dtype=torch.float64)
    turn = random_rotations(1, 7)[0]
    joints[0, 1] = joints[0, 0] @ turn.T + 0.1
    r_hand = hand_rotations(joints, torch.full((1, 1, 21), 1 / 21, dtype=torch.float64), [(0, 1)])
    assert float(geodesic(r_hand[0, 0], turn)) < 1e-6
    r_obj = torch.eye(3, dtype=torch.float64)[None, None]
    for alpha, target in ((0.0, r_obj[0, 0]), (1.0, turn)):
        fused = fuse_rotations(r_obj, r_hand, torch.tensor([[alpha]], dtype=torch.float64))
        assert float(geodesic(fused[0, 0], target)) < 1e-6
    t, delta = translations(
        torch.ones(1, 3, dtype=torch.float64),
        torch.tensor([0.5], dtype=torch.float64),
        torch.ones(1, 3, dtype=torch.float64),
    )
    assert torch.allclose(delta, torch.full((1, 3), 0.5, dtype=torch.float64)) and torch.allclose(
        t, torch.full((1, 3), 1.5, dtype=torch.float64)
    )


def test_training_steps_reduce_the_loss_on_a_fixed_batch():
    """The losses are wired to the parameters: a few AdamW steps fit a batch where alpha must move."""
    from workers.compose.training import forward_batch

    torch.manual_seed(0)
    config = ComPoseConfig.preset_config("cpu", attention_pairs=1, joint_blocks=1)
    model = ComPoseNet(config)
    batch = window_batch(config, batch=4)
    truth = random_rotations(12, 5).reshape(4, 3, 3, 3)
    batch.update(
        r_obj=truth,
        r_gt=truth,
        t_gt=batch["centroid"].clone(),
        spread=torch.full((4, 3), 0.05, dtype=torch.float64),
        gaps=torch.tensor([[2, 1]] * 4),
    )
    optimizer = torch.optim.AdamW(model.parameters(), lr=3e-3)
    first = None
    for _ in range(25):
        loss, *_ = forward_batch(model, batch)
        first = float(loss.detach()) if first is None else first
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert float(loss.detach()) < 0.5 * first


def _write_train_config(path, run_config, out, epochs=3):
    path.write_text(
        yaml.safe_dump(
            {
                "run": str(run_config),
                "out": str(out),
                "seed": 0,
                "threads": 1,
                "model": {"preset": "cpu", "evidence": True, "overrides": {"attention_pairs": 1, "joint_blocks": 1}},
                "data": {"max_gap": 2, "windows_per_video": 16, "val_videos": 1},
                "drift": {"weight": 1.0, "frames": 5, "segments": 2},
                "optim": {"epochs": epochs, "batch_size": 4},
            }
        )
    )
    return path


def _finished_training_builds_no_network(config_path, monkeypatch) -> None:
    """A finished run answers before the network exists: the `paper` preset would load DINOv2 for nothing."""
    from workers.compose import training
    from workers.compose.train_config import load_train_config

    def no_network(*args, **kwargs):
        raise AssertionError("a finished training run built the network")

    def no_videos(model_config):
        raise AssertionError("a finished training run prepared its videos")

    monkeypatch.setattr(training, "ComPoseNet", no_network)
    config = load_train_config(str(config_path))
    assert training.train(config, no_videos) == os.path.join(config.out, "model")


def _metric_epochs(out) -> list[str]:
    """The epochs with a complete row in ``metrics.csv``."""
    with open(out / "metrics.csv") as f:
        return [row["epoch"] for row in csv.DictReader(f) if None not in row.values() and row.get("seconds")]


@pytest.mark.slow
def test_train_killed_mid_run_resumes_to_the_same_model_then_the_stage_and_eval_use_it(
    synth_corpus, tmp_path, monkeypatch
):
    import signal
    import subprocess
    import sys
    import time

    from safetensors.torch import load_file

    run_config = write_config(
        tmp_path / "inputs.yaml", synth_corpus / "manifest.csv", PERCEPTION_STAGES, store=tmp_path / "store"
    )
    straight = _write_train_config(tmp_path / "straight.yaml", run_config, tmp_path / "straight")
    assert "checkpoint:" in run_cli("train", str(straight), "--no-progress", check=True).stdout
    assert _metric_epochs(tmp_path / "straight") == ["1", "2", "3"]

    killed = _write_train_config(tmp_path / "killed.yaml", run_config, tmp_path / "killed")
    compose = os.path.join(os.path.dirname(sys.executable), "compose")
    child = subprocess.Popen(
        [compose, "train", str(killed), "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    metrics = tmp_path / "killed" / "metrics.csv"
    while time.monotonic() < deadline and not (metrics.exists() and _metric_epochs(tmp_path / "killed")):
        time.sleep(0.02)  # until the first epoch's row is in (the file exists, empty, while it is written)
    child.send_signal(signal.SIGKILL)
    child.wait()
    done = _metric_epochs(tmp_path / "killed")
    assert done and done != ["1", "2", "3"], "the kill came too late to test resuming"
    resumed = run_cli("train", str(killed), "--no-progress", check=True)
    assert f"resuming from {tmp_path / 'killed' / 'last'} after epoch {len(done)}" in resumed.stderr
    assert _metric_epochs(tmp_path / "killed") == ["1", "2", "3"]
    a = load_file(str(tmp_path / "straight" / "model" / "model.safetensors"))
    b = load_file(str(tmp_path / "killed" / "model" / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)

    _write_train_config(killed, run_config, tmp_path / "killed", epochs=4)
    changed = run_cli("train", str(killed), "--no-progress")
    assert changed.returncode == 2 and "another config" in changed.stderr
    assert "already finished" in run_cli("train", str(straight), "--no-progress", check=True).stderr
    _finished_training_builds_no_network(straight, monkeypatch)
    info = json.loads((tmp_path / "straight" / "model" / "config.json").read_text())
    with open(tmp_path / "straight" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    best = min(rows, key=lambda r: float(r["val_loss"]))
    assert info["model"]["attention_pairs"] == 1 and info["epochs"] == 3
    assert info["epoch"] == int(best["epoch"]) and info["metrics"]["val_loss"] == pytest.approx(
        float(best["val_loss"])
    ), "model/ is the epoch with the lowest validation loss"

    stages = {**PERCEPTION_STAGES, "compose": {"checkpoint": str(tmp_path / "straight" / "model")}}
    pipeline_config = write_config(
        tmp_path / "run.yaml", synth_corpus / "manifest.csv", stages, store=tmp_path / "store"
    )
    run_cli("run", str(pipeline_config), check=True)
    store = tmp_path / "store" / "compose"
    video_dir = sorted(p for p in store.iterdir() if not p.name.startswith("_"))[0]
    key_dir = next(p for p in video_dir.iterdir() if p.is_dir())
    trajectory = pq.read_table(key_dir / "trajectory.parquet")
    pairs = pq.read_table(key_dir / "pairs.parquet")
    assert len(trajectory) == 16 and len(pairs) == 15
    weights = np.array(pairs.column("joint_weights").to_pylist())
    assert np.allclose(weights.sum(axis=1), 1.0)
    alpha = pairs.column("alpha").to_numpy()
    assert ((alpha >= 0) & (alpha <= 1)).all()
    report = run_cli("eval", "--pred", str(pipeline_config), "--gt", str(synth_corpus), check=True)
    for label in ("object only", "hand only", "fixed alpha=0.5", "full pipeline"):
        assert label in report.stdout


@pytest.mark.slow
def test_shipped_checkpoint_loads_and_a_missing_one_fails_the_video_clearly(synth_corpus, tmp_path):
    model = load_model(resolve_checkpoint(os.path.join("workers", "compose", "checkpoints", "cpu"), "k"), "k")
    assert model.config.preset == "cpu"
    stages = {**PERCEPTION_STAGES, "compose": {"checkpoint": str(tmp_path / "missing")}}
    config = write_config(tmp_path / "run.yaml", synth_corpus / "manifest.csv", stages)
    result = run_cli("run", str(config))
    assert result.returncode == 1
    status = run_cli("status", str(config)).stdout
    assert "no_checkpoint" in status and "stages.compose.checkpoint" in status


@pytest.mark.slow
def test_videos_the_compose_stage_cannot_track_fail_with_their_own_code(synth_corpus, tmp_path):
    one_frame = {**PERCEPTION_STAGES, "decode": {"max_frames": 1}, "compose": {}}
    blind = {
        **PERCEPTION_STAGES,
        "mask": {"backend": {"name": "synthetic", "miss_probability": 1.0}},
        "hands": {"backend": {"name": "synthetic", "drop_probability": 1.0}},
        "compose": {},
    }
    for name, stages, code in (("short", one_frame, "too_short"), ("blind", blind, "no_cues")):
        config = write_config(tmp_path / f"{name}.yaml", synth_corpus / "manifest.csv", stages, store=tmp_path / name)
        result = run_cli("run", str(config))
        assert result.returncode == 1
        status = run_cli("status", str(config)).stdout
        assert status.count("FAILED compose ") == 2 and status.count(f"[{code}]") == 2, status
        assert len(list((tmp_path / name / "hands").rglob("_COMPLETE.json"))) == 2, "upstream work stays finished"


@pytest.mark.slow
def test_training_config_errors_name_the_file_and_what_is_wrong(synth_corpus, tmp_path):
    bad_key = tmp_path / "bad.yaml"
    bad_key.write_text(yaml.safe_dump({"run": "x.yaml", "out": "o", "optim": {"epoch": 3}}))
    result = run_cli("train", str(bad_key))
    assert result.returncode == 2 and f"{bad_key}: optim.epoch" in result.stderr
    no_hands = write_config(
        tmp_path / "inputs.yaml",
        synth_corpus / "manifest.csv",
        {k: v for k, v in PERCEPTION_STAGES.items() if k != "hands"},
        store=tmp_path / "store",
    )
    missing = _write_train_config(tmp_path / "train.yaml", no_hands, tmp_path / "out")
    result = run_cli("train", str(missing))
    assert result.returncode == 2 and "needs the stages decode, mask, pointmap, hands; missing: hands" in result.stderr


def test_a_run_resumes_on_another_device_or_thread_count_but_not_with_another_recipe():
    from workers.compose.train_config import TrainConfig
    from workers.compose.training import _same_run

    started = TrainConfig(run="r.yaml", out="o", device="cuda", threads=16)
    assert _same_run(started.model_dump(), TrainConfig(run="r.yaml", out="o", device="cpu", threads=2))
    saved_before_devices = {k: v for k, v in started.model_dump().items() if k != "device"}
    assert _same_run(saved_before_devices, TrainConfig(run="r.yaml", out="o"))
    assert not _same_run(started.model_dump(), TrainConfig(run="r.yaml", out="o", optim={"lr": 1e-3}))


@pytest.mark.slow
def test_blind_turns_are_filled_only_for_a_checkpoint_trained_with_them(synth_corpus, tmp_path):
    """A checkpoint's network learnt on one object cue: compose (and the anchor after it) feeds it that cue."""
    import shutil

    from workers.formats import column_array

    fills = {}
    for trained in (False, True):
        checkpoint = tmp_path / f"ckpt_{trained}"
        shutil.copytree(os.path.join("workers", "compose", "checkpoints", "cpu"), checkpoint)
        saved = json.loads((checkpoint / "config.json").read_text())
        saved.setdefault("train", {}).setdefault("model", {})["fill_blind_turns"] = trained
        (checkpoint / "config.json").write_text(json.dumps(saved))
        stages = {**PERCEPTION_STAGES, "compose": {"checkpoint": str(checkpoint)}, "anchor": {}}
        store = tmp_path / f"store_{trained}"
        config = write_config(tmp_path / f"run_{trained}.yaml", synth_corpus / "manifest.csv", stages, store=store)
        run_cli("run", str(config), "--no-progress", check=True)
        info = json.loads(next((store / "compose").rglob("compose.json")).read_text())
        pairs = pq.read_table(next((store / "compose").rglob("pairs.parquet")))
        icp, filled = column_array(pairs, "q_obj_xyzw", (4,)), column_array(pairs, "q_obj_filled_xyzw", (4,))
        fills[trained] = (info["fill_blind_turns"], bool(np.allclose(icp, filled)))
    assert fills[False] == (False, True), "trained without: ICP's rotation is what is fused"
    assert fills[True] == (True, False), "trained with: some blind turn of the synthetic objects is filled"
