"""The whole pipeline on a synthetic corpus, then the exports: LeRobot v3, MCAP, and the HTML report in Chromium."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml

from workers.compose.confidence import CAUSES
from workers.formats import column_array

from conftest import PERCEPTION_STAGES, run_cli, write_config
from helpers.mcap_check import mcap_problems

pytestmark = [pytest.mark.slow]

ROBOT_FPS = 5
"""The robot view's steps per second here (20 in a real dataset): every step is a software-rendered image."""
ALL_STAGES = {
    **PERCEPTION_STAGES,
    "compose": {},
    "anchor": {"every": 4},
    "feasibility": {"time_scale": 4.0, "grasp_spins": 4, "grasp_tilts_deg": [0.0]},
    "mcap": {},
    "report": {"thumbnails": 3},
    "robot_view": {"fps": ROBOT_FPS},
    "lerobot": {},
}


@pytest.fixture(scope="module")
def finished_run(synth_corpus, tmp_path_factory):
    folder = tmp_path_factory.mktemp("full_run")
    config = write_config(folder / "run.yaml", synth_corpus / "manifest.csv", ALL_STAGES, store=folder / "store")
    result = run_cli("run", str(config))
    assert result.returncode == 0, result.stdout + result.stderr
    return config


def test_full_run_writes_every_stage_and_a_rerun_is_cached(finished_run):
    store = finished_run.parent / "store"
    for stage in ("compose", "anchor", "feasibility", "robot_view", "mcap", "report"):
        assert len(list((store / stage).rglob("_COMPLETE.json"))) == 2, stage
    verdicts = [json.loads(p.read_text()) for p in (store / "feasibility").rglob("feasibility.json")]
    assert all(set(v) >= {"passed", "reasons", "T_base_cam", "T_eef_obj", "scale", "summary"} for v in verdicts)
    anchor = json.loads(next((store / "anchor").rglob("anchor.json")).read_text())
    assert anchor["anchors"] and all(a["reason"] and 0.0 <= a["weight"] <= 1.0 for a in anchor["anchors"])
    assert 0.0 <= anchor["confident_share"] <= 1.0 and anchor["longest_confident_frames"] >= 1
    trajectory = pq.read_table(next((store / "anchor").rglob("trajectory.parquet")))
    confidence = trajectory.column("confidence").to_numpy()
    assert confidence[0] == 1.0 and np.all((confidence > 0) & (confidence <= 1)), "frame 0 is exact (aligned there)"
    assert set(trajectory.column("confidence_cue").to_pylist()[1:]) <= set(CAUSES)
    again = run_cli("run", str(finished_run), check=True)
    assert "all cached" in again.stdout


def robot_views(store: Path) -> list[pd.DataFrame]:
    """Each video's robot_view.parquet, in video id order (the order of the export's episodes)."""
    paths = sorted((store / "robot_view").rglob("robot_view.parquet"), key=lambda p: p.relative_to(store).parts[1])
    return [pd.read_parquet(p) for p in paths]


def test_the_robot_view_replays_the_retimed_path_on_robot_time(finished_run):
    from workers.formats import decode_frame

    store = finished_run.parent / "store"
    verdicts = sorted((store / "feasibility").rglob("feasibility.json"), key=lambda p: p.relative_to(store).parts[1])
    for view, verdict_path in zip(robot_views(store), verdicts, strict=True):
        verdict = json.loads(verdict_path.read_text())
        duration = verdict["summary"]["duration_s"]
        assert len(view) == int(np.ceil(duration * ROBOT_FPS - 1e-9)) + 1, "one step per 1/fps until the last frame"
        assert np.allclose(view["timestamp_s"], np.arange(len(view)) / ROBOT_FPS)
        assert view["demonstration_s"].iloc[-1] == pytest.approx(15 / 24) and view["frame_index"].iloc[-1] == 15
        assert (np.diff(view["frame_index"]) >= 0).all() and view["frame_index"].iloc[0] == 0
        images = [decode_frame(view["jpeg"].iloc[k]) for k in (0, len(view) - 1)]
        assert images[0].shape == (240, 320, 3) and images[0].std() > 10, "a scene, not a blank frame"
        assert np.abs(images[0].astype(int) - images[1]).mean() > 0.5, "the arm moved between the first and last step"
    info = json.loads(next((store / "robot_view").rglob("robot_view.json")).read_text())
    assert info["camera"] == "frontview" and info["fps"] == ROBOT_FPS and len(info["intrinsics"]) == 4


def test_lerobot_export_has_the_v3_layout_and_reads_back(finished_run, synth_corpus, tmp_path):
    out = tmp_path / "dataset"
    result = run_cli(
        "export", "lerobot", str(finished_run), "--out", str(out), "--set", "include_failed=true", check=True
    )
    assert "2 episodes" in result.stdout
    lengths = [len(view) for view in robot_views(finished_run.parent / "store")]
    total = sum(lengths)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 2 and info["fps"] == ROBOT_FPS
    assert info["features"]["observation.state"]["shape"] == [8]
    assert info["features"]["source.pose_confidence"]["shape"] == [1]
    # Only what a robot supplies is an observation (lerobot's policies take every observation.* as robot state).
    assert {k for k in info["features"] if k.startswith("observation.")} == {
        "observation.state",
        "observation.images.robot",
    }
    assert [k for k, v in info["features"].items() if v["dtype"] == "video"] == ["observation.images.robot"]
    assert info["cameras"]["observation.images.robot"]["camera"] == "frontview"
    assert info["source_videos"]["names"] == ["video"]
    assert all((out / "source" / "video" / f"episode_{k:06d}.mp4").is_file() for k in range(2))
    import av

    with av.open(str(out / "videos" / "observation.images.robot" / "chunk-000" / "file-000.mp4")) as container:
        packets = sorted((packet.pts, packet.is_keyframe) for packet in container.demux(video=0) if packet.size)
    keyframes = [k for k, (_, key) in enumerate(packets) if key]
    assert np.diff(keyframes).max() <= 2, "a keyframe every 2 frames, as lerobot's writer: fast random access"
    prompts = pd.read_csv(synth_corpus / "manifest.csv").sort_values("video_id")["prompt"].tolist()
    tasks = pd.read_parquet(out / "meta" / "tasks.parquet")
    assert list(tasks.columns) == ["task_index"] and set(tasks.index) == set(prompts)
    episodes = pd.read_parquet(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    assert [list(t) for t in episodes["tasks"]] == [[p] for p in prompts]
    assert list(episodes["length"]) == lengths and list(episodes["dataset_from_index"]) == [0, lengths[0]]
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet").to_pandas()
    assert len(data) == info["total_frames"] == total
    assert np.array_equal(data["index"], np.arange(total)) and list(data["frame_index"][:3]) == [0, 1, 2]
    assert np.allclose(data["timestamp"][:3], [0.0, 1 / ROBOT_FPS, 2 / ROBOT_FPS], atol=1e-6)
    assert [tasks.index[k] for k in data["task_index"][[0, lengths[0]]]] == prompts
    state = np.stack(data["observation.state"].to_numpy())
    action = np.stack(data["action"].to_numpy())
    first = slice(0, lengths[0] - 1)
    assert np.allclose(action[first], state[1 : lengths[0]]) and np.allclose(
        np.linalg.norm(state[:, 3:7], axis=1), 1.0, atol=1e-5
    )
    for column in ("observation.state", "source.object_pose"):  # one quaternion sign along each episode
        quats = np.stack(data[column].to_numpy())[:, 3:7]
        same_episode = data["episode_index"].to_numpy()[1:] == data["episode_index"].to_numpy()[:-1]
        assert (np.einsum("ij,ij->i", quats[1:], quats[:-1])[same_episode] > 0).all(), column
    joints = np.stack(data["source.hand_joints"].to_numpy())
    detected = data["source.hand_detected"].to_numpy() > 0.5
    assert np.isfinite(joints[detected]).all() and np.isnan(joints[~detected]).all()
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert stats["observation.state"]["count"] == [total] and len(stats["observation.images.robot"]["mean"]) == 3
    assert not list(tmp_path.glob(".dataset.partial-*"))

    again = run_cli("export", "lerobot", str(finished_run), "--out", str(out), "--set", "include_failed=true")
    assert again.returncode == 2 and "--overwrite" in again.stderr


def test_a_cut_export_keeps_the_robot_steps_of_the_longest_confident_run(finished_run, tmp_path):
    out = tmp_path / "dataset"
    args = ("--set", "include_failed=true", "--set", "cut_to_confident=true")
    run_cli("export", "lerobot", str(finished_run), "--out", str(out), *args, check=True)
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet").to_pandas()
    assert (data["source.pose_confidence"] >= 0.5).all(), "every kept step replays a confident frame"
    ledgers = (finished_run.parent / "store" / "lerobot").rglob("export_videos.parquet")  # the run's, and this one's
    ledger = max(ledgers, key=lambda path: path.stat().st_mtime)
    record = json.loads((ledger.parent / "export.json").read_text())
    rows = pq.read_table(ledger).to_pylist()
    views = dict(zip([row["video_id"] for row in rows], robot_views(finished_run.parent / "store")))
    episodes = [row for row in rows if row["skipped"] is None]
    assert episodes and record["exported"] == len(episodes) and record["skipped"] == len(rows) - len(episodes)
    assert [row["episode_index"] for row in episodes] == list(range(len(episodes)))
    for episode in episodes:
        assert episode["length"] < len(views[episode["video_id"]]) or episode["first_frame"] == 0
        assert episode["robot_duration_s"] == pytest.approx((episode["length"] - 1) / ROBOT_FPS, abs=1e-3)
    assert np.allclose(data["timestamp"][:2], [0.0, 1 / ROBOT_FPS]), "a cut episode's time starts at 0"


def test_a_dataset_that_fails_validation_is_never_published(finished_run, tmp_path, monkeypatch):
    """The engine's export path: the stage's publish fills a staging folder and checks it; a failed check
    leaves nothing at --out and no staging folder behind (and an existing --out untouched)."""
    from pipeline.config import load_config
    from pipeline.publish import export
    from pipeline.stage import PublishError
    from workers.export import lerobot as lerobot_export

    def reject(path):
        assert os.path.isfile(os.path.join(path, "meta", "info.json")), "validation sees the complete staged dataset"
        raise ValueError("bad dataset")

    monkeypatch.setattr(lerobot_export, "validate_lerobot", reject)
    loaded = load_config(str(finished_run))
    with pytest.raises(PublishError, match="failed validation, nothing was published: bad dataset"):
        export(loaded, "lerobot", str(tmp_path / "out"), overrides={"include_failed": True}, progress=False)
    assert not (tmp_path / "out").exists() and list(tmp_path.iterdir()) == []
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("old")
    with pytest.raises(PublishError):
        export(
            loaded, "lerobot", str(tmp_path / "out"), overwrite=True, overrides={"include_failed": True}, progress=False
        )
    assert (tmp_path / "out" / "keep.txt").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == [
        "out"
    ]


def test_a_publish_killed_between_its_two_renames_is_recovered(tmp_path):
    from pipeline.publish import recover, staging_dir

    target = tmp_path / "dataset"
    parked = tmp_path / ".dataset.old-1234abcd"
    parked.mkdir()
    (parked / "info.json").write_text("previous")
    leftover = staging_dir(str(target))
    recover(str(target))
    assert (target / "info.json").read_text() == "previous", "the parked dataset is back in place"
    assert not parked.exists() and not os.path.exists(leftover), "leftovers of the killed publish are gone"


def test_mcap_files_have_foxglove_schemas_topics_counts_and_times(finished_run, tmp_path):
    from mcap.reader import make_reader

    result = run_cli("export", "mcap", str(finished_run), "--out", str(tmp_path / "mcap"), check=True)
    assert "2 MCAP files" in result.stdout
    files = sorted((tmp_path / "mcap").glob("*.mcap"))
    assert {p.name: mcap_problems(p) for p in files} == {p.name: [] for p in files}
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(files[0].read_bytes()[: files[0].stat().st_size // 2])
    assert mcap_problems(cut), "the structural check finds a file cut in half"
    path = files[0]
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.id: s.name for s in summary.schemas.values()}
        topics = {c.topic: schemas[c.schema_id] for c in summary.channels.values()}
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        times = {}
        for _, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, []).append(message.log_time)
    assert topics == {
        "/camera/image": "foxglove.CompressedImage",
        "/camera/calibration": "foxglove.CameraCalibration",
        "/tf/object": "foxglove.FrameTransform",
        "/tf/camera": "foxglove.FrameTransform",
        "/tf/camera_motion": "foxglove.FrameTransform",
        "/tf/eef": "foxglove.FrameTransform",
        "/hand/skeleton": "foxglove.SceneUpdate",
        "/object/points": "foxglove.PointCloud",
        "/compose/fusion": "compose.Fusion",
        "/object/confidence": "compose.Confidence",
        "/tf/object_gt": "foxglove.FrameTransform",
    }
    assert counts["/compose/fusion"] == 15 and counts["/tf/camera"] == 1  # the static transform once
    assert all(counts[t] == 16 for t in topics if t not in ("/compose/fusion", "/tf/camera"))
    assert times["/camera/image"] == [int(round(k / 24 * 1e9)) for k in range(16)]
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    with open(path, "rb") as f:
        schema, _, message = next(make_reader(f).iter_messages(topics=["/camera/calibration"]))
    assert schema.encoding == "protobuf"
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    calibration = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(message.data)
    video = pd.read_parquet(next((finished_run.parent / "store" / "decode" / path.stem).rglob("video.parquet"))).iloc[0]
    assert calibration.frame_id == "camera" and (calibration.width, calibration.height) == (video.width, video.height)
    assert np.allclose(list(calibration.K), [video.fx, 0, video.cx, 0, video.fy, video.cy, 0, 0, 1])

    with open(path, "rb") as f:  # the camera's motion: the point map's T_cam0_cam, under the static base -> camera0
        schema, _, last = list(make_reader(f).iter_messages(topics=["/tf/camera_motion"]))[-1]
    transforms = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        transforms.Add(file)
    motion = message_factory.GetMessageClass(transforms.FindMessageTypeByName(schema.name)).FromString(last.data)
    points = pq.read_table(next((finished_run.parent / "store" / "pointmap" / path.stem).rglob("points.parquet")))
    assert all(points.column("cam_pose_valid").to_pylist()), "the synthetic corpus's camera moves"
    expected_t = column_array(points, "cam_t_xyz_m", (3,))[-1]
    expected_q = column_array(points, "cam_quat_xyzw", (4,))[-1]
    assert (motion.parent_frame_id, motion.child_frame_id) == ("camera0", "camera")
    got_q = [motion.rotation.x, motion.rotation.y, motion.rotation.z, motion.rotation.w]
    assert np.allclose([motion.translation.x, motion.translation.y, motion.translation.z], expected_t)
    assert np.allclose(got_q, expected_q) and np.linalg.norm(expected_t) > 0.01


def test_mcap_runs_on_the_capture_clock_of_the_manifests_start_time(finished_run, synth_corpus, tmp_path):
    """Only the MCAP reads ``start_time``: given for one video, that video's MCAP is rewritten on its clock
    and everything else stays cached."""
    from mcap.reader import make_reader

    manifest = pd.read_csv(synth_corpus / "manifest.csv")
    for column in ("uri", "depth_uri", "gt_uri"):
        manifest[column] = [str(synth_corpus / value) for value in manifest[column]]
    manifest["start_time"] = ["2026-03-01T13:00:00.5+01:00"] + [""] * (len(manifest) - 1)
    manifest.to_csv(tmp_path / "manifest.csv", index=False)
    config = {**yaml.safe_load(finished_run.read_text()), "corpus": str(tmp_path / "manifest.csv")}
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(config))
    run = run_cli("run", str(tmp_path / "run.yaml"), "--no-progress", check=True)
    assert re.search(r"^mcap\s+1\s+1\s", run.stdout, re.M) and re.search(r"^decode\s+0\s+2\s", run.stdout, re.M), (
        run.stdout
    )
    run_cli("export", "mcap", str(tmp_path / "run.yaml"), "--out", str(tmp_path / "mcap"), check=True)
    start = 1772366400_500000000  # 2026-03-01T12:00:00.5Z
    for path, offset in zip(sorted((tmp_path / "mcap").glob("*.mcap")), (start, 0)):
        with open(path, "rb") as f:
            messages = list(make_reader(f).iter_messages(topics=["/camera/image"]))
        assert [m.log_time for _, _, m in messages] == [offset + int(round(k / 24 * 1e9)) for k in range(16)]


def test_the_report_scores_a_video_as_compose_eval_scores_the_full_pipeline(finished_run, synth_corpus, tmp_path):
    scores = tmp_path / "eval.json"
    run_cli("eval", "--pred", str(finished_run), "--gt", str(synth_corpus), "--out", str(scores), check=True)
    full = {r["video_id"]: r for r in json.loads(scores.read_text())["videos"] if r["variant"] == "full"}
    reports = [json.loads(p.read_text()) for p in (finished_run.parent / "store" / "report").rglob("report.json")]
    assert sorted(r["video_id"] for r in reports) == sorted(full)
    assert all(r["camera_moving"] for r in reports), "the point map's camera motion is taken out and said so"
    for report in reports:
        assert report["ARE_deg"] == pytest.approx(full[report["video_id"]]["are_deg"], abs=1e-9)
        assert report["ATE_m"] == pytest.approx(full[report["video_id"]]["ate"], abs=1e-12)


def test_html_report_loads_every_image_in_headless_chromium(finished_run, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("Debian's chromium package is not installed (scripts/setup.sh installs it)")
    out = tmp_path / "report"
    run_cli("export", "report", str(finished_run), "--out", str(out), check=True)
    page = (out / "index.html").read_text()
    assert page.count("<img ") == 6 and "Status and timings" in page and "camera motion taken out" in page
    assert re.search(r"<td class=l>\d (passed|retimed|not feasible)", page)  # the robot verdicts, not "done"
    probe = out / "probe.html"
    probe.write_text(
        page + '<script>window.addEventListener("load", () => document.body.setAttribute("data-images", '
        'Array.from(document.images).map(i => (i.complete && i.naturalWidth > 0) ? "1" : "0").join("")));</script>'
    )
    dom = subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=5000",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    assert 'data-images="111111"' in dom


def lerobot_python() -> str:
    """The lerobot environment's python (LEROBOT_PYTHON, built by `make test`); skips without it, fails in CI."""
    python = os.environ.get("LEROBOT_PYTHON")
    if not python or not os.path.exists(python):
        if os.environ.get("CI"):
            pytest.fail("LEROBOT_PYTHON must name the lerobot environment's python in CI (`make test` builds it)")
        pytest.skip("set LEROBOT_PYTHON to a python with lerobot 0.4.x (`make test` builds .venv-lerobot)")
    return python


@pytest.fixture(scope="module")
def export_for_lerobot(finished_run, tmp_path_factory) -> tuple[Path, Path]:
    """(the lerobot environment's python, the finished run exported once for lerobot's own tools, which
    only read it)."""
    python = Path(lerobot_python())
    out = tmp_path_factory.mktemp("lerobot_export") / "dataset"
    run_cli("export", "lerobot", str(finished_run), "--out", str(out), "--set", "include_failed=true", check=True)
    return python, out


def in_lerobot_env(args: list, tmp_path: Path, timeout: int = 600) -> subprocess.CompletedProcess:
    """``args`` run in the lerobot environment, offline, with a private Hugging Face home."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env |= {"HF_HOME": str(tmp_path / "hf"), "HF_HUB_OFFLINE": "1"}
    return subprocess.run(
        [str(a) for a in args], capture_output=True, text=True, timeout=timeout, cwd=tmp_path, env=env
    )


def exported_with_the_placement_camera(finished_run: Path, tmp_path: Path) -> Path:
    """The finished run exported to ``tmp_path / "placed"`` with the robot view rendered from each video's own
    placement camera (in a copy of the store: the other tests count the finished run's robot views)."""
    placed = yaml.safe_load(finished_run.read_text())
    placed["stages"]["robot_view"] = {**(placed["stages"].get("robot_view") or {}), "camera": "placement"}
    placed["store"] = str(tmp_path / "placed_store")
    shutil.copytree(finished_run.parent / "store", placed["store"])
    config = tmp_path / "placed.yaml"
    config.write_text(yaml.safe_dump(placed))
    out = tmp_path / "placed"
    run_cli("export", "lerobot", str(config), "--out", str(out), "--set", "include_failed=true", check=True)
    return out


@pytest.mark.lerobot
def test_lerobot_itself_loads_the_export_offline_with_a_fixed_or_a_placement_camera(
    finished_run, synth_corpus, tmp_path, export_for_lerobot
):
    """lerobot 0.4.4's LeRobotDataset, in its own environment (LEROBOT_PYTHON, built by `make test`), reads the
    export with robosuite's fixed camera and the one whose camera is each video's placement (in each episode's
    row of meta/episodes, where lerobot keeps per-episode columns)."""
    python, out = export_for_lerobot
    placed = exported_with_the_placement_camera(finished_run, tmp_path)
    info = json.loads((placed / "meta" / "info.json").read_text())["cameras"]["observation.images.robot"]
    assert info["camera"] == "placement" and "meta/episodes" in info["per_episode"] and "episodes" not in info
    rows = pd.read_parquet(placed / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    intrinsics = rows["cameras/observation.images.robot/intrinsics"].tolist()
    assert len(intrinsics) == 2 and all(len(k) == 4 and k[0] > 0 for k in intrinsics)
    assert all(len(t) == 3 for t in rows["cameras/observation.images.robot/T_base_cam/t_xyz_m"])

    helper = Path(__file__).parent / "helpers" / "lerobot_load.py"
    result = in_lerobot_env([python, helper, out, placed], tmp_path)  # one process: lerobot's import takes 20 s
    assert result.returncode == 0, result.stderr[-3000:]
    seen, seen_placed = (json.loads(line) for line in result.stdout.strip().splitlines()[-2:])
    prompts = pd.read_csv(synth_corpus / "manifest.csv").sort_values("video_id")["prompt"].tolist()
    lengths = [len(view) for view in robot_views(finished_run.parent / "store")]
    assert seen["length"] == sum(lengths) and seen["num_episodes"] == 2 and seen["fps"] == ROBOT_FPS
    assert seen["boundaries"] == [[0, lengths[0]], [lengths[0], sum(lengths)]]
    assert seen["tasks"] == prompts and seen["last_task"] == prompts[-1]
    assert (
        seen["second_episode_index"] == 1 and seen["image_shape"] == [3, 240, 320] and 0.05 < seen["image_mean"] < 0.95
    )
    assert seen["state_shape"] == [8]
    assert seen["policy_features"] == {
        "observation.state": "STATE",
        "observation.images.robot": "VISUAL",
        "action": "ACTION",
    }
    assert (
        seen_placed["num_episodes"] == 2
        and "cameras/observation.images.robot/intrinsics" in seen_placed["episode_columns"]
    )


@pytest.mark.lerobot
def test_lerobot_trains_act_on_the_robot_inputs_alone(tmp_path, export_for_lerobot):
    """`lerobot-train` (ACT, two steps on the CPU, no pretrained backbone: nothing is downloaded) on the export:
    its policy's inputs are the robot's state and camera, nothing from the human video."""
    python, out = export_for_lerobot
    train = python.parent / "lerobot-train"
    args = [
        "--dataset.repo_id=local/compose-export",
        f"--dataset.root={out}",
        "--dataset.video_backend=pyav",
        "--policy.type=act",
        "--policy.pretrained_backbone_weights=null",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--steps=2",
        "--log_freq=1",
        "--batch_size=2",
        "--num_workers=0",
        "--save_checkpoint=false",
        "--wandb.enable=false",
        f"--output_dir={tmp_path / 'train'}",
    ]
    result = in_lerobot_env([train, *args], tmp_path, timeout=900)
    log = result.stdout + result.stderr
    assert result.returncode == 0 and "End of training" in log, log[-3000:]
    assert re.search(r"step:2 .*loss:\d", log), "two optimisation steps with a finite loss"


@pytest.mark.lerobot
def test_lerobot_aggregates_the_export_with_a_dataset_its_own_writer_made(finished_run, tmp_path, export_for_lerobot):
    """`aggregate_datasets` refuses datasets whose features (video codec and format included), fps or robot type
    differ: the export aggregates with one that `LeRobotDataset.create` wrote with the same features."""
    python, out = export_for_lerobot
    helper = Path(__file__).parent / "helpers" / "lerobot_aggregate.py"
    result = in_lerobot_env([python, helper, out, tmp_path / "work"], tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    seen = json.loads(result.stdout.strip().splitlines()[-1])
    ours = sum(len(view) for view in robot_views(finished_run.parent / "store"))
    assert seen["num_episodes"] == 3 and seen["length"] == ours + 6 and seen["last_task"] == "written by lerobot"
    assert seen["codec"] == "av1" and seen["last_image_shape"] == [3, 240, 320]


@pytest.mark.lerobot
def test_lerobot_dataset_viz_renders_an_episode_of_the_export(tmp_path, export_for_lerobot):
    """`lerobot-dataset-viz` (torchcodec on the system's FFmpeg, which scripts/setup_lerobot.sh installs) saves
    an episode as a Rerun recording."""
    python, out = export_for_lerobot
    args = ["--repo-id", "local/compose-export", "--root", str(out), "--episode-index", "1", "--save", "1"]
    args += ["--output-dir", str(tmp_path / "viz"), "--num-workers", "0"]
    result = in_lerobot_env([python.parent / "lerobot-dataset-viz", *args], tmp_path)
    assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
    recording = tmp_path / "viz" / "local_compose-export_episode_1.rrd"
    assert recording.is_file() and recording.stat().st_size > 10_000


def test_export_with_no_passing_video_says_why_and_writes_nothing(finished_run, tmp_path):
    strict = yaml.safe_load(finished_run.read_text())
    strict["stages"]["feasibility"] = {  # no slower retries: each would replay the clip again, twice as slow
        **strict["stages"]["feasibility"],
        "tracking_position_tolerance_m": 1e-6,
        "tracking_retries": 0,
    }
    config = finished_run.parent / "strict.yaml"
    config.write_text(yaml.safe_dump(strict))
    result = run_cli("export", "lerobot", str(config), "--out", str(tmp_path / "dataset"))
    assert result.returncode == 2 and "no video passed the feasibility check" in result.stderr
    assert (
        result.stderr.count("OSC tracking error over tolerance") == 2 and "--set include_failed=true" in result.stderr
    )
    assert not (tmp_path / "dataset").exists() and not list(tmp_path.glob(".dataset.partial-*"))


def test_a_fixed_robot_camera_is_said_once_and_the_placement_cameras_go_in_each_episodes_row():
    from pipeline.stage import StageError
    from stages.lerobot import IMAGE_KEY, RobotCamera
    from workers.formats import Pose, RobotViewInfo

    def view(camera="frontview", width=320, fx=300.0, x=0.0):
        return RobotViewInfo(
            camera=camera,
            width=width,
            height=240,
            fps=20,
            intrinsics=(fx, fx, 160.0, 120.0),
            T_base_cam=Pose(t_xyz_m=(x, 0, 1)),
        )

    fixed = RobotCamera()
    assert fixed.add(view()) == {} and fixed.add(view()) == {}
    assert fixed.info() == {IMAGE_KEY: view().model_dump(mode="json")}, "one camera for every episode: said once"
    placed = RobotCamera()
    rows = [placed.add(view("placement", fx=300.0, x=0.1)), placed.add(view("placement", fx=250.0, x=0.2))]
    assert [
        (r[f"cameras/{IMAGE_KEY}/intrinsics"][0], r[f"cameras/{IMAGE_KEY}/T_base_cam/t_xyz_m"][0]) for r in rows
    ] == [
        (300.0, 0.1),
        (250.0, 0.2),
    ]
    assert rows[0][f"cameras/{IMAGE_KEY}/T_base_cam/quat_xyzw"] == [0.0, 0.0, 0.0, 1.0]
    info = placed.info()[IMAGE_KEY]
    assert {k: info[k] for k in ("camera", "width", "height", "fps")} == {
        "camera": "placement",
        "width": 320,
        "height": 240,
        "fps": 20,
    }
    assert "meta/episodes" in info["per_episode"] and "intrinsics" not in info, "info.json does not grow per episode"
    for first, second in ((view(), view(width=640)), (view(), view("placement")), (view(), view(fx=250.0))):
        camera = RobotCamera()
        camera.add(first)
        with pytest.raises(StageError, match="rerun with --stage robot_view --force") as error:
            camera.add(second)
        assert error.value.code == "mixed_robot_views"
