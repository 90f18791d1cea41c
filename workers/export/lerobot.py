"""Writing a LeRobot dataset in format v3.0 (what lerobot 0.4 and later read) with pyarrow and pandas.

Layout (paths relative to the dataset root)::

    meta/info.json                       codebase_version "v3.0", fps, features, totals, path templates
    meta/tasks.parquet                   pandas frame indexed by the task string, column task_index
    meta/stats.json                      per-feature min / max / mean / std / count / q01 ... q99
    meta/episodes/chunk-XXX/file-XXX.parquet   one row per episode, 1,000 episodes a file: length, global
                                         index range, data and video file addresses, video time range, stats
    data/chunk-XXX/file-XXX.parquet      frames of many episodes, up to ``data_files_size_in_mb``
    videos/observation.images.<camera>/chunk-XXX/file-XXX.mp4   AV1 (or H.264), a keyframe every 2, one per episode
    source/<name>/episode_XXXXXX.mp4     videos that are not features (lerobot's policies take every video
                                         feature as an input), aligned frame for frame with the episode

Dataset time is ``frame_index / fps`` with ``fps`` the integer nominal rate, as lerobot's
timestamp checks expect. ``action[t]`` is the commanded target of step t+1 (the last frame holds).

Episodes are written as they come from an iterable, so an export holds one episode's frames and at most
one data file's and one episodes file's rows at a time; the dataset stats are merged episode by episode.
"""

from __future__ import annotations

import io
import itertools
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from workers.video_io import Codec

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_FILE_SIZE_MB = 100
VIDEO_FILE_SIZE_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
SOURCE_VIDEO_PATH = "source/{name}/episode_{episode_index:06d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PER_FILE = 1000
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
INDEX_COLUMNS = ("frame_index", "episode_index", "index", "task_index")
KEYFRAME_INTERVAL = 2
"""A keyframe every 2 frames, as lerobot's own writer encodes: a training loader reads frames at random."""


Frames = Callable[[], list[np.ndarray]]
"""A loader of an episode's images, (H, W, 3) uint8 RGB at the export size, run when the episode is written."""


@dataclass
class Episode:
    """One exported video: per-frame vectors (T, D) keyed by feature name, its task, its video features'
    frames (keyed by feature name, ``observation.images.<camera>``) and videos kept beside the features
    (keyed by name, written to ``SOURCE_VIDEO_PATH``)."""

    task: str
    vectors: dict[str, np.ndarray]
    videos: dict[str, Frames]
    beside: dict[str, Frames] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    """More columns of its ``meta/episodes`` row (lerobot keeps columns it does not know), named as lerobot
    names its own (``group/key/field``); they must not collide with the standard ones."""

    @property
    def length(self) -> int:
        return len(next(iter(self.vectors.values())))


@dataclass(frozen=True)
class FeatureSpec:
    names: list[str]
    dtype: str = "float32"


def _stats(values: np.ndarray) -> dict[str, list]:
    """Per-dimension stats over the rows without a NaN (a feature's "not seen" frames); count is their number,
    and a feature never seen in the episode has zeros (and count 0, so merging gives it no weight)."""
    v = values.astype(np.float64)
    v = v[np.isfinite(v).all(axis=1)]
    if not len(v):
        v = np.zeros((1, values.shape[1]))
        count = 0
    else:
        count = len(v)
    out = {
        "min": v.min(axis=0),
        "max": v.max(axis=0),
        "mean": v.mean(axis=0),
        "std": v.std(axis=0),
        "count": np.array([count]),
    }
    for q in QUANTILES:
        out[f"q{int(round(q * 100)):02d}"] = np.quantile(v, q, axis=0)
    return {k: np.asarray(x).tolist() for k, x in out.items()}


def _image_stats(frames: list[np.ndarray]) -> dict[str, list]:
    """Per-channel stats of images scaled to [0, 1], shaped (3, 1, 1) as lerobot stores them."""
    sample = np.stack(frames[:: max(1, len(frames) // 16)]).astype(np.float64) / 255.0
    pixels = sample.reshape(-1, 3)
    stats = _stats(pixels)
    return {k: (np.asarray(v).reshape(-1, 1, 1).tolist() if k != "count" else [len(sample)]) for k, v in stats.items()}


def file_address(number: int) -> dict[str, int]:
    """Where the ``number``-th file of a kind (data, video, episode metadata) lives: ``chunks_size`` files a
    chunk, as the path templates and the episode rows name them."""
    return {"chunk_index": number // CHUNKS_SIZE, "file_index": number % CHUNKS_SIZE}


QUANTILE_KEYS = tuple(f"q{int(round(q * 100)):02d}" for q in QUANTILES)


class MergedStats:
    """Dataset stats from episode stats, merged one episode at a time: exact count / min / max / mean / std
    (Chan's pairwise update of the mean and the sum of squared deviations); quantiles count-weighted. An
    episode where the feature was never seen (count 0) carries no weight; a feature seen in none keeps the
    first episode's zeros."""

    def __init__(self) -> None:
        self.first: dict | None = None
        self.count = 0
        self.mean = self.m2 = self.low = self.high = np.zeros(0)
        self.quantiles: dict[str, np.ndarray] = {}

    def add(self, stats: dict) -> None:
        self.first = self.first or stats
        count = int(stats["count"][0])
        if count == 0:
            return
        mean, std = np.asarray(stats["mean"], np.float64), np.asarray(stats["std"], np.float64)
        low, high = np.asarray(stats["min"]), np.asarray(stats["max"])
        weighted = {k: count * np.asarray(stats[k], np.float64) for k in QUANTILE_KEYS}
        if self.count == 0:
            self.mean, self.m2, self.low, self.high, self.quantiles = mean, count * std**2, low, high, weighted
        else:
            total = self.count + count
            delta = mean - self.mean
            self.mean = self.mean + delta * (count / total)
            self.m2 = self.m2 + count * std**2 + delta**2 * (self.count * count / total)
            self.low, self.high = np.minimum(self.low, low), np.maximum(self.high, high)
            self.quantiles = {k: self.quantiles[k] + weighted[k] for k in QUANTILE_KEYS}
        self.count += count

    def result(self) -> dict:
        out: dict = {"count": [self.count]}
        if self.count == 0:
            return (self.first or {}) | out
        out["mean"] = self.mean.tolist()
        out["std"] = np.sqrt(self.m2 / self.count).tolist()
        out["min"] = self.low.tolist()
        out["max"] = self.high.tolist()
        for key in QUANTILE_KEYS:
            out[key] = (self.quantiles[key] / self.count).tolist()
        return out


def write_lerobot(
    write_bytes: Callable[[str, bytes], None],
    episodes: Iterable[Episode],
    features: dict[str, FeatureSpec],
    fps: int,
    size: tuple[int, int],
    robot_type: str = "panda",
    extra_info: Callable[[], dict] | None = None,
    codec: Codec = "av1",
) -> dict:
    """Write the dataset through ``write_bytes(relative_path, data)``, each episode as it comes; returns
    info.json's content (with the keys ``extra_info()`` gives once every episode is written, which lerobot's
    readers leave alone)."""
    import os
    import tempfile

    from workers.video_io import encode_mp4

    stream = iter(episodes)
    head = next(stream, None)
    if head is None:
        raise ValueError("no episode to export")
    video_keys = list(head.videos)
    beside_names = list(head.beside)

    def encode(frames: list[np.ndarray]) -> bytes:
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "episode.mp4")
            encode_mp4(path, frames, fps, keyframe_interval=KEYFRAME_INTERVAL, codec=codec)
            with open(path, "rb") as f:
                return f.read()

    task_index: dict[str, int] = {}
    width, height = size
    data_rows: list[pa.Table] = []
    data_file, data_bytes = 0, 0
    episode_rows: list[dict] = []
    merged: dict[str, MergedStats] = {}
    index = episodes_written = 0

    def flush_episodes() -> None:
        nonlocal episode_rows
        if episode_rows:
            buffer = io.BytesIO()
            pa.Table.from_pylist(episode_rows).to_pandas().to_parquet(buffer)
            write_bytes(
                EPISODES_PATH.format(**file_address((episodes_written - 1) // EPISODES_PER_FILE)), buffer.getvalue()
            )
            episode_rows = []

    def flush_data() -> None:
        nonlocal data_rows, data_file, data_bytes
        if data_rows:
            buffer = io.BytesIO()
            pq.write_table(pa.concat_tables(data_rows), buffer, compression="zstd")
            write_bytes(DATA_PATH.format(**file_address(data_file)), buffer.getvalue())
            data_rows, data_bytes = [], 0
            data_file += 1

    for episode_index, episode in enumerate(itertools.chain([head], stream)):
        length = episode.length
        task_index.setdefault(episode.task, len(task_index))
        frame_index = np.arange(length, dtype=np.int64)
        columns = {
            "timestamp": pa.array((frame_index / fps).astype(np.float32)),
            "frame_index": pa.array(frame_index),
            "episode_index": pa.array(np.full(length, episode_index, np.int64)),
            "index": pa.array(np.arange(index, index + length, dtype=np.int64)),
            "task_index": pa.array(np.full(length, task_index[episode.task], np.int64)),
        }
        stats = {
            "timestamp": _stats((frame_index / fps)[:, None]),
            "frame_index": _stats(frame_index[:, None]),
            "episode_index": _stats(np.full((length, 1), episode_index)),
            "index": _stats(np.arange(index, index + length)[:, None]),
            "task_index": _stats(np.full((length, 1), task_index[episode.task])),
        }
        for name, spec in features.items():
            values = np.asarray(episode.vectors[name], dtype=spec.dtype).reshape(length, len(spec.names))
            if len(spec.names) == 1:
                columns[name] = pa.array(values[:, 0])  # shape (1,) is a scalar column to lerobot's reader
            else:
                columns[name] = pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), len(spec.names))
            stats[name] = _stats(values)
        table = pa.table(columns)
        if data_rows and data_bytes + table.nbytes > DATA_FILE_SIZE_MB * 1024 * 1024:
            flush_data()
        data_rows.append(table)
        data_bytes += table.nbytes

        if list(episode.videos) != video_keys or list(episode.beside) != beside_names:
            raise ValueError(f"episode {episode_index}: videos {list(episode.videos)} differ from episode 0's")
        for key, load in episode.videos.items():
            frames = load()
            if len(frames) != length:
                raise ValueError(f"episode {episode_index}: {len(frames)} {key} frames for {length} rows")
            stats[key] = _image_stats(frames)
            write_bytes(VIDEO_PATH.format(video_key=key, **file_address(episode_index)), encode(frames))
        for name, load in episode.beside.items():
            frames = load()
            if len(frames) != length:
                raise ValueError(f"episode {episode_index}: {len(frames)} {name} frames for {length} rows")
            write_bytes(SOURCE_VIDEO_PATH.format(name=name, episode_index=episode_index), encode(frames))
        row = {
            "episode_index": episode_index,
            "tasks": [episode.task],
            "length": length,
            **{f"data/{k}": v for k, v in file_address(data_file).items()},
            "dataset_from_index": index,
            "dataset_to_index": index + length,
            **{f"meta/episodes/{k}": v for k, v in file_address(episode_index // EPISODES_PER_FILE).items()},
        }
        for key in video_keys:
            row |= {f"videos/{key}/{k}": v for k, v in file_address(episode_index).items()}
            row[f"videos/{key}/from_timestamp"] = 0.0
            row[f"videos/{key}/to_timestamp"] = length / fps
        for feature, values in stats.items():
            merged.setdefault(feature, MergedStats()).add(values)
            for stat, value in values.items():
                # As lerobot's writer stores them: image stats keep their (3, 1, 1) nesting, counts are integers,
                # and so are the extremes of the integer columns.
                integer = stat == "count" or (stat in ("min", "max") and feature in INDEX_COLUMNS)
                dtype = np.int64 if integer else np.float64
                row[f"stats/{feature}/{stat}"] = np.asarray(value, dtype=dtype).tolist()
        if clash := sorted(set(episode.metadata) & set(row)):
            raise ValueError(f"episode {episode_index}: metadata columns {clash} are lerobot's own")
        episode_rows.append(row | episode.metadata)
        index += length
        episodes_written += 1
        if episodes_written % EPISODES_PER_FILE == 0:
            flush_episodes()
    flush_data()
    flush_episodes()
    import pandas as pd

    buffer = io.BytesIO()
    tasks = list(task_index)
    pd.DataFrame({"task_index": list(range(len(tasks)))}, index=pd.Index(tasks, name="task")).to_parquet(buffer)
    write_bytes("meta/tasks.parquet", buffer.getvalue())
    write_bytes("meta/stats.json", json.dumps({k: m.result() for k, m in merged.items()}, indent=2).encode())

    scalar = lambda dtype: {"dtype": dtype, "shape": [1], "names": None}
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": episodes_written,
        "total_frames": index,
        "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_SIZE_MB,
        "video_files_size_in_mb": VIDEO_FILE_SIZE_MB,
        "fps": int(fps),
        "splits": {"train": f"0:{episodes_written}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": {
            **{
                key: {
                    "dtype": "video",
                    "shape": [height, width, 3],
                    "names": ["height", "width", "channels"],
                    "info": {
                        "video.height": height,
                        "video.width": width,
                        "video.codec": codec,
                        "video.pix_fmt": "yuv420p",
                        "video.is_depth_map": False,
                        "video.fps": int(fps),
                        "video.channels": 3,
                        "has_audio": False,
                    },
                }
                for key in video_keys
            },
            **{
                name: {"dtype": spec.dtype, "shape": [len(spec.names)], "names": spec.names}
                for name, spec in features.items()
            },
            "timestamp": scalar("float32"),
            "frame_index": scalar("int64"),
            "episode_index": scalar("int64"),
            "index": scalar("int64"),
            "task_index": scalar("int64"),
        },
        **({"source_videos": {"path": SOURCE_VIDEO_PATH, "names": beside_names}} if beside_names else {}),
        **(extra_info() if extra_info else {}),
    }
    write_bytes("meta/info.json", json.dumps(info, indent=2).encode())
    return info


def validate_lerobot(root: str) -> dict:
    """Check a dataset on local disk against its own metadata; raises ValueError naming the first problem."""
    import glob
    import os

    import av
    import pandas as pd

    def need(path: str) -> str:
        full = os.path.join(root, path)
        if not os.path.isfile(full):
            raise ValueError(f"{root}: missing {path}")
        return full

    with open(need("meta/info.json")) as f:
        info = json.load(f)
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise ValueError(f"{root}: codebase_version is {info.get('codebase_version')!r}, expected {CODEBASE_VERSION!r}")
    files = sorted(glob.glob(os.path.join(root, "meta", "episodes", "chunk-*", "file-*.parquet")))
    if not files:
        raise ValueError(f"{root}: missing {EPISODES_PATH.format(chunk_index=0, file_index=0)}")
    episodes = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    tasks = pd.read_parquet(need("meta/tasks.parquet"))
    need("meta/stats.json")
    if len(episodes) != info["total_episodes"] or len(tasks) != info["total_tasks"]:
        raise ValueError(f"{root}: info.json totals disagree with the episodes / tasks tables")
    video_keys = [k for k, v in info["features"].items() if v["dtype"] == "video"]
    total = 0
    read_path, by_episode = "", {}
    for _, episode in episodes.iterrows():
        data_path = info["data_path"].format(
            chunk_index=int(episode["data/chunk_index"]), file_index=int(episode["data/file_index"])
        )
        if data_path != read_path:  # episodes come in file order: each data file is read once
            data = pq.read_table(need(data_path), columns=["index", "episode_index", "frame_index", "task_index"])
            read_path, by_episode = data_path, dict(tuple(data.to_pandas().groupby("episode_index", sort=False)))
        rows = by_episode.get(episode["episode_index"], data.schema.empty_table().to_pandas())
        expected = np.arange(episode["dataset_from_index"], episode["dataset_to_index"])
        if len(rows) != episode["length"] or not np.array_equal(rows["index"].to_numpy(), expected):
            raise ValueError(f"{root}: episode {episode['episode_index']} rows do not match its index range")
        if tasks.index[int(rows["task_index"].iloc[0])] != episode["tasks"][0]:
            raise ValueError(f"{root}: episode {episode['episode_index']} task index does not name its task")
        paths = [
            info["video_path"].format(
                video_key=key,
                chunk_index=int(episode[f"videos/{key}/chunk_index"]),
                file_index=int(episode[f"videos/{key}/file_index"]),
            )
            for key in video_keys
        ]
        beside = info.get("source_videos", {})
        paths += [
            beside["path"].format(name=name, episode_index=int(episode["episode_index"]))
            for name in beside.get("names", [])
        ]
        for path in paths:
            with av.open(need(path)) as container:
                count = sum(1 for _ in container.decode(video=0))
            if count != episode["length"]:
                raise ValueError(f"{root}: {path} has {count} frames for an episode of {episode['length']}")
        total += int(episode["length"])
    if total != info["total_frames"]:
        raise ValueError(f"{root}: episodes hold {total} frames, info.json says {info['total_frames']}")
    return info
