"""Aggregate an exported dataset with one written by lerobot's own writer, offline, and print what the
aggregate holds as JSON.

Run with the interpreter of the lerobot environment: ``python lerobot_aggregate.py EXPORT WORK_DIR``. The
lerobot-written dataset has the export's features (``LeRobotDataset.create`` with lerobot's default video
encoding) and one short episode of synthetic frames; ``aggregate_datasets`` refuses datasets whose features,
fps or robot type differ, so a successful aggregate says the export is what lerobot itself writes.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ["HF_HUB_OFFLINE"] = "1"

import numpy as np
from lerobot.datasets.aggregate import aggregate_datasets
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import DEFAULT_FEATURES

export, work = Path(sys.argv[1]), Path(sys.argv[2])
info = json.loads((export / "meta" / "info.json").read_text())
features = {  # as a user declares them: without the video info lerobot's writer fills in, shapes as tuples
    key: {"dtype": spec["dtype"], "shape": tuple(spec["shape"]), "names": spec["names"]}
    for key, spec in info["features"].items()
    if key not in DEFAULT_FEATURES
}
written = LeRobotDataset.create(
    "local/lerobot-written",
    fps=info["fps"],
    root=work / "lerobot-written",
    robot_type=info["robot_type"],
    features=features,
    use_videos=True,
)
rng = np.random.default_rng(0)
for _ in range(6):
    frame: dict = {"task": "written by lerobot"}
    for key, spec in features.items():
        if spec["dtype"] == "video":
            frame[key] = rng.integers(0, 255, spec["shape"], dtype=np.uint8)
        else:
            frame[key] = rng.normal(size=spec["shape"]).astype(spec["dtype"])
    written.add_frame(frame)
written.save_episode()
written.finalize()

aggregate_datasets(
    ["local/compose-export", "local/lerobot-written"],
    "local/aggregate",
    roots=[export, work / "lerobot-written"],
    aggr_root=work / "aggregate",
)
both = LeRobotDataset("local/aggregate", root=work / "aggregate", video_backend="pyav")
last = both[len(both) - 1]
print(
    json.dumps(
        {
            "length": len(both),
            "num_episodes": both.num_episodes,
            "last_task": last["task"],
            "last_image_shape": list(last["observation.images.robot"].shape),
            "codec": both.meta.features["observation.images.robot"]["info"]["video.codec"],
        }
    )
)
