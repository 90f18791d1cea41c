"""``compose train``: train the ComPose network on a corpus with ground truth; rerunning the same command resumes."""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline.console import LogFileOption, ProgressOption, VerboseOption, die, setup_logging

if TYPE_CHECKING:
    from workers.compose.network import ComPoseConfig
    from workers.compose.train_config import TrainConfig
    from workers.compose.training import TrainVideo

log = logging.getLogger("compose.train")


def run_paths(config: TrainConfig) -> list[str]:
    return config.run if isinstance(config.run, list) else [config.run]


def input_stages() -> list[str]:
    """The stages the network's inputs come from, in their order."""
    from stages.compose import NETWORK_INPUTS

    return list(dict.fromkeys(a.stage for a in NETWORK_INPUTS))


def check_input_stages(config: TrainConfig) -> None:
    """Each run config loads and has the stages the network's inputs come from (checked before torch loads)."""
    from pipeline.config import load_config

    needed = input_stages()
    for path in run_paths(config):
        if missing := [n for n in needed if n not in {s.name for s in load_config(path).stages}]:
            raise ValueError(f"{path}: training needs the stages {', '.join(needed)}; missing: {', '.join(missing)}")


def prepare_videos(config: TrainConfig, model_config: ComPoseConfig) -> list[TrainVideo]:
    """Run the input stages of each of ``config.run`` (cached), then every finished video's inputs and ground truth."""
    from tqdm import tqdm

    from pipeline.config import load_config
    from pipeline.executor import InProcessExecutor
    from pipeline.plan import Plan
    from pipeline.stage import StageError
    from stages.compose import NETWORK_INPUTS, read_video_inputs
    from workers.compose.training import train_video
    from workers.datasets.gt_corpus import GroundTruth
    from workers.geometry.rotations import quat_to_matrix

    videos = []
    for run, path in enumerate(run_paths(config)):
        loaded = load_config(path)
        summary = InProcessExecutor(loaded, only=set(input_stages())).run()
        log.info("input stages of %s: %s", path, summary.render().splitlines()[-1])
        plan = Plan(loaded)
        found = 0
        for video in tqdm(plan.videos, desc="preparing windows", unit="video", disable=None):
            reader = plan.finished_inputs(video, NETWORK_INPUTS, "compose train")
            if reader is None:
                log.warning("video %s: input stages did not finish; skipped", video.video_id)
                continue
            inputs = read_video_inputs(
                reader,
                model_config.crop_size,
                config.data.crop_margin,
                config.object_cue.min_points,
                model_config.cloud_points,
            )
            try:
                gt = GroundTruth.of(video, "compose train").poses_at(inputs.source_frame_index)
            except StageError as exc:
                raise ValueError(exc.message) from None
            prepared = train_video(video.video_id, inputs, quat_to_matrix(gt.quat_xyzw), gt.t_xyz_m, gt.valid, config)
            videos.append(replace(prepared, run=run))
            found += 1
        if not found:
            raise ValueError(f"{path}: no video finished the input stages; see `compose status {path}`")
    return videos


def train(
    config: Annotated[str, typer.Argument(help="training config YAML, e.g. configs/train_cpu.yaml")],
    progress: ProgressOption = None,
    verbose: VerboseOption = False,
    log_file: LogFileOption = None,
) -> None:
    """Train the ComPose network on a corpus with ground truth; rerun the same command to resume."""
    from pipeline.config import ConfigError
    from workers.compose.train_config import load_train_config

    setup_logging(verbose, log_file)
    try:
        loaded = load_train_config(config)  # both checked before torch is imported (seconds)
        check_input_stages(loaded)
        from workers.compose.training import train as run_training

        final = run_training(loaded, lambda model_config: prepare_videos(loaded, model_config), progress=progress)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        die(str(exc))
    typer.echo(f"checkpoint: {final}")
