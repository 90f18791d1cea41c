"""The LeRobot writer on its own: episodes written as they come, episode metadata in files of bounded size,
dataset stats merged one episode at a time."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

import workers.export.lerobot as writer
from workers.export.lerobot import Episode, FeatureSpec, MergedStats, _stats, validate_lerobot, write_lerobot

KEY = "observation.images.robot"
NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper"]


def test_merged_stats_equal_the_stats_of_all_rows_at_once():
    """Merging per-episode stats gives the count, mean, std, min and max of the concatenated rows; an episode
    where the feature was never seen (all NaN) carries no weight."""
    rng = np.random.default_rng(3)
    episodes = [rng.normal(loc=k, scale=1 + k, size=(n, 4)) for k, n in enumerate((5, 40, 1, 17))]
    episodes.insert(2, np.full((6, 4), np.nan))
    merged = MergedStats()
    for values in episodes:
        merged.add(_stats(values))
    result = merged.result()
    rows = np.concatenate([v for v in episodes if np.isfinite(v).all()])
    assert result["count"] == [len(rows)]
    for stat, expected in [("mean", rows.mean(0)), ("std", rows.std(0)), ("min", rows.min(0)), ("max", rows.max(0))]:
        assert np.allclose(result[stat], expected, rtol=1e-12, atol=1e-12), stat
    unseen = MergedStats()
    unseen.add(_stats(np.full((3, 2), np.nan)))
    assert unseen.result()["count"] == [0] and unseen.result()["mean"] == [0.0, 0.0]


def test_episodes_are_written_as_they_come_and_their_metadata_rolls_over_files(tmp_path, monkeypatch):
    """Five episodes, two episode rows a file: three metadata files, each row naming its own file; the writer
    asks for an episode only after writing the one before (it holds one episode at a time) and for info.json's
    extra keys at the end; the dataset passes validation and its stats count every frame; without one
    episode's rows in its data file it fails validation."""
    monkeypatch.setattr(writer, "EPISODES_PER_FILE", 2)
    log: list[str] = []

    def episodes():
        for k in range(5):
            log.append(f"make {k}")
            frames = [np.full((32, 32, 3), 40 * k + 8 * t, np.uint8) for t in range(4)]
            state = np.tile(np.arange(8, dtype=np.float64) + k, (4, 1))
            yield Episode(
                task=f"task {k % 2}",
                vectors={"observation.state": state, "action": state + 0.5},
                videos={KEY: lambda frames=frames: frames},
            )

    def write_bytes(path: str, data: bytes) -> None:
        log.append(f"write {path}")
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_bytes(data)

    features = {"observation.state": FeatureSpec(NAMES), "action": FeatureSpec(NAMES)}
    made = lambda: {"episodes_made": sum(line.startswith("make") for line in log)}
    info = write_lerobot(write_bytes, episodes(), features, 20, (32, 32), extra_info=made)
    for k in range(4):
        video = f"write videos/{KEY}/chunk-000/file-{k:03d}.mp4"
        assert log.index(video) < log.index(f"make {k + 1}"), "episode k + 1 was read before episode k was written"
    files = sorted((tmp_path / "meta" / "episodes" / "chunk-000").glob("file-*.parquet"))
    assert [f.name for f in files] == ["file-000.parquet", "file-001.parquet", "file-002.parquet"]
    for number, path in enumerate(files):
        table = pd.read_parquet(path)
        assert table["episode_index"].tolist() == list(range(2 * number, min(2 * number + 2, 5)))
        assert set(table["meta/episodes/file_index"]) == {number}
    assert info["total_episodes"] == 5 and info["total_frames"] == 20 and info["total_tasks"] == 2
    assert info["episodes_made"] == 5, "info.json's extra keys are asked for once every episode is written"
    assert validate_lerobot(str(tmp_path))["total_episodes"] == 5
    stats = json.loads((tmp_path / "meta" / "stats.json").read_text())
    assert stats["observation.state"]["count"] == [20] and stats["episode_index"]["max"] == [4.0]
    assert np.allclose(stats["observation.state"]["mean"], np.arange(8) + 2.0)
    data = tmp_path / "data" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(data)
    pq.write_table(table.filter(pc.not_equal(table["episode_index"], 3)), data)
    with pytest.raises(ValueError, match="episode 3 rows do not match its index range"):
        validate_lerobot(str(tmp_path))


def test_a_dataset_without_its_episode_metadata_is_refused(tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text(json.dumps({"codebase_version": writer.CODEBASE_VERSION}))
    with pytest.raises(ValueError, match=r"missing meta/episodes/chunk-000/file-000\.parquet"):
        validate_lerobot(str(Path(tmp_path)))


def test_an_episodes_own_columns_land_in_its_metadata_row_and_may_not_replace_lerobots(tmp_path):
    def write_bytes(path: str, data: bytes) -> None:
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_bytes(data)

    def episode(k: int, metadata: dict) -> Episode:
        state = np.tile(np.arange(8, dtype=np.float64) + k, (3, 1))
        frames = [np.full((16, 16, 3), 60 * k, np.uint8)] * 3
        return Episode("task", {"observation.state": state}, {KEY: lambda: frames}, metadata=metadata)

    features = {"observation.state": FeatureSpec(NAMES)}
    column = f"cameras/{KEY}/intrinsics"
    write_lerobot(
        write_bytes, (episode(k, {column: [300.0 - k, 300.0, 8.0, 8.0]}) for k in range(2)), features, 20, (16, 16)
    )
    rows = pd.read_parquet(tmp_path / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    assert [list(v) for v in rows[column]] == [[300.0, 300.0, 8.0, 8.0], [299.0, 300.0, 8.0, 8.0]]
    with pytest.raises(ValueError, match=r"episode 0: metadata columns \['length'\] are lerobot's own"):
        write_lerobot(lambda path, data: None, iter([episode(0, {"length": 5})]), features, 20, (16, 16))
