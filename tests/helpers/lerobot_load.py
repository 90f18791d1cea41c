"""Load exported datasets with lerobot's own reader, offline, and print what it sees in each as a JSON line.

Run with the interpreter of the lerobot environment (``make`` builds ``.venv-lerobot``):
``python lerobot_load.py DATASET_ROOT [DATASET_ROOT ...]`` (one process: importing lerobot takes 20 s here).
"""

from __future__ import annotations

import json
import os
import sys

os.environ["HF_HUB_OFFLINE"] = "1"

from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import dataset_to_policy_features

for root in sys.argv[1:]:
    dataset = LeRobotDataset(
        "local/compose-export", root=root, video_backend="pyav"
    )  # torchcodec needs system FFmpeg libraries
    episodes = dataset.meta.episodes
    last = dataset[len(dataset) - 1]
    first_of_second = dataset[int(episodes[1]["dataset_from_index"])] if dataset.num_episodes > 1 else None
    image = dataset[0]["observation.images.robot"]
    print(
        json.dumps(
            {
                "length": len(dataset),
                "num_episodes": dataset.num_episodes,
                "episode_columns": list(episodes.column_names),
                "fps": dataset.fps,
                "boundaries": [[int(e["dataset_from_index"]), int(e["dataset_to_index"])] for e in episodes],
                "tasks": [dataset[int(e["dataset_from_index"])]["task"] for e in episodes],
                "last_task": last["task"],
                "second_episode_index": int(first_of_second["episode_index"]) if first_of_second is not None else None,
                "image_shape": list(image.shape),
                "image_mean": float(image.float().mean()),
                "state_shape": list(dataset[0]["observation.state"].shape),
                "policy_features": {
                    k: str(v.type.name) for k, v in dataset_to_policy_features(dataset.meta.features).items()
                },
                "hand_joints_finite": bool(dataset[0]["source.hand_joints"].isfinite().all()),
            }
        )
    )
