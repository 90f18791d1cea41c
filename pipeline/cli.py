"""The ``compose`` command line.

Heavy libraries (PyAV, OpenCV, torch, Ray, ...) are imported only inside the commands that need
them, so ``compose --help`` is instant.
"""

from __future__ import annotations

import logging
import sys
from typing import Annotated, Optional

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Turn videos of hands handling objects into robot demonstration datasets.")

ConfigArg = Annotated[str, typer.Argument(help="run config YAML, e.g. configs/local.yaml")]


def _setup_logging(verbose: bool) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    logger = logging.getLogger("compose")
    logger.handlers[:] = [handler]
    logger.setLevel(logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False


def _load(config_path: str):
    from pipeline.config import ConfigError, load_config

    try:
        return load_config(config_path)
    except ConfigError as exc:
        _die(str(exc))


def _die(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(2)


@app.command()
def run(
    config: ConfigArg,
    stage: Annotated[Optional[list[str]], typer.Option("--stage", help="run only this stage and what it needs; with --force, recompute it and everything downstream")] = None,
    force: Annotated[bool, typer.Option(help="recompute instead of using cached results (all stages, or --stage and its downstream)")] = False,
    progress: Annotated[Optional[bool], typer.Option("--progress/--no-progress", help="progress bar (default: when stderr is a terminal)")] = None,
    address: Annotated[Optional[str], typer.Option(help="run on Ray: 'local', 'auto' (a running cluster) or ray://HEAD:10001")] = None,
    verbose: Annotated[bool, typer.Option("--verbose", "-v")] = False,
) -> None:
    """Run the configured stages over the corpus; cached results are reused."""
    from pipeline.corpus import CorpusError
    from pipeline.executor import InProcessExecutor
    from pipeline.graph import GraphError

    _setup_logging(verbose)
    loaded = _load(config)
    selected = set(stage or [])
    selection = {"force": selected or {s.name for s in loaded.stages}} if force else {"only": selected or None}
    try:
        if address is not None or loaded.run.executor.kind == "ray":
            from pipeline.ray_executor import RayExecutor

            executor = RayExecutor(loaded, address=None if address == "local" else address, progress=progress, **selection)
        else:
            executor = InProcessExecutor(loaded, progress=progress, **selection)
    except (CorpusError, GraphError, ValueError) as exc:
        _die(str(exc))
    summary = executor.run()
    typer.echo(summary.render())
    if summary.failed:
        raise typer.Exit(1)


SUBMIT_EXCLUDES = [".venv", ".git", "data", "runs", "bench/results", "*.egg-info", "__pycache__", ".pytest_cache",
                   ".hypothesis"]


@app.command()
def submit(
    config: ConfigArg,
    address: Annotated[str, typer.Option(help="the cluster's Ray Jobs address, e.g. http://HEAD:8265")],
    wait: Annotated[bool, typer.Option(help="wait for the job to finish and print its log tail")] = False,
    timeout: Annotated[float, typer.Option(help="with --wait: give up after this many seconds")] = 3600.0,
) -> None:
    """Submit `compose run CONFIG` to a Ray cluster through the Ray Jobs API; prints the job id.

    The project's working tree is uploaded as the job's working directory, so the cluster imports
    this code; its Python environment must hold the project's dependencies (requirements.lock).
    Follow progress from here with `compose status CONFIG`.
    """
    import os
    import time

    from ray.job_submission import JobStatus, JobSubmissionClient

    loaded = _load(config)
    project_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    relative = os.path.relpath(loaded.path, project_root)
    config_in_job = loaded.path if relative.startswith("..") else relative
    client = JobSubmissionClient(address)
    job_id = client.submit_job(
        entrypoint=f"python -m pipeline.cli run {config_in_job} --address auto --no-progress",
        runtime_env={"working_dir": project_root, "excludes": SUBMIT_EXCLUDES},
        metadata={"config": loaded.path},
    )
    typer.echo(job_id)
    if not wait:
        return
    deadline = time.monotonic() + timeout
    terminal = {JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.STOPPED}
    while (state := client.get_job_status(job_id)) not in terminal and time.monotonic() < deadline:
        time.sleep(1.0)
    typer.echo("\n".join(client.get_job_logs(job_id).splitlines()[-20:]))
    typer.echo(f"job {job_id}: {state}")
    if state != JobStatus.SUCCEEDED:
        raise typer.Exit(1)


@app.command()
def status(config: ConfigArg) -> None:
    """Per stage, how many videos are done / failed / pending, and why each failed video failed."""
    from pipeline.corpus import CorpusError
    from pipeline.graph import GraphError
    from pipeline.status import collect_status

    loaded = _load(config)
    try:
        report = collect_status(loaded)
    except (CorpusError, GraphError) as exc:
        _die(str(exc))
    typer.echo(report.render())


@app.command()
def synth(
    out: Annotated[str, typer.Option(help="output directory (videos + manifest.csv)")],
    videos: Annotated[int, typer.Option(min=1, help="number of clips")] = 3,
    seed: Annotated[int, typer.Option(help="random seed; the same seed gives the same bytes")] = 0,
    frames: Annotated[int, typer.Option(min=2, help="frames per clip")] = 48,
    size: Annotated[str, typer.Option(help="frame size WxH")] = "320x240",
    fps: Annotated[float, typer.Option(min=1, help="frame rate")] = 24.0,
) -> None:
    """Write a small synthetic corpus of videos and its manifest, ready for `compose run`."""
    from workers.synth import SynthSpec, write_corpus

    try:
        width, height = (int(v) for v in size.lower().split("x"))
    except ValueError:
        _die(f"--size must look like 320x240, got {size!r}")
    manifest = write_corpus(out, SynthSpec(videos=videos, seed=seed, frames=frames, width=width, height=height, fps=fps))
    typer.echo(f"wrote {videos} videos and {manifest}")


@app.command("eval")
def evaluate(
    pred: Annotated[str, typer.Option(help="a run config (.yaml) or a directory of <video_id>/trajectory.parquet")],
    gt: Annotated[list[str], typer.Option(help="a ground-truth corpus directory; repeat for one column group per dataset")],
    out: Annotated[Optional[str], typer.Option(help="write the results as JSON here")] = None,
) -> None:
    """Score trajectories against ground truth: RRE, RTE, ARE, ATE, TCC per method variant and dataset."""
    import json

    from workers.evaluation.predictions import load_predictions
    from workers.evaluation.report import evaluate as run_evaluation

    try:
        predictions = load_predictions(pred)
        report = run_evaluation(predictions, gt)
    except (FileNotFoundError, ValueError) as exc:
        _die(str(exc))
    typer.echo(report.render())
    if out:
        with open(out, "w") as f:
            json.dump(report.to_json(), f, indent=2)
        typer.echo(f"wrote {out}")
    if not report.datasets:
        raise typer.Exit(1)


@app.command()
def train(
    config: Annotated[str, typer.Argument(help="training config YAML, e.g. configs/train_cpu.yaml")],
    progress: Annotated[Optional[bool], typer.Option("--progress/--no-progress", help="progress bars (default: when stderr is a terminal)")] = None,
    verbose: Annotated[bool, typer.Option("--verbose", "-v")] = False,
) -> None:
    """Train the ComPose network on a corpus with ground truth; rerun the same command to resume."""
    from pipeline.config import ConfigError

    _setup_logging(verbose)
    from workers.compose.training import load_train_config, train as run_training

    try:
        final = run_training(load_train_config(config), progress=progress)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        _die(str(exc))
    typer.echo(f"checkpoint: {final}")


export_app = typer.Typer(no_args_is_help=True, help="Export results for other tools (LeRobot, Foxglove).")
app.add_typer(export_app, name="export")


def _run_stage_on_top(config: str, stage: str, overrides: dict | None, progress: bool | None):
    """Run ``stage`` (added to the config if absent) and what it needs; cached work is reused."""
    from pipeline.config import ConfigError, with_stage
    from pipeline.corpus import CorpusError
    from pipeline.executor import InProcessExecutor
    from pipeline.graph import GraphError

    try:
        loaded = with_stage(_load(config), stage, overrides)
        if loaded.run.executor.kind == "ray":
            from pipeline.ray_executor import RayExecutor

            summary = RayExecutor(loaded, progress=progress, only={stage}).run()
        else:
            summary = InProcessExecutor(loaded, progress=progress, only={stage}).run()
    except (ConfigError, CorpusError, GraphError, ValueError) as exc:
        _die(str(exc))
    typer.echo(summary.render(), err=True)
    return loaded, summary


def _publish(source_fs, source_dir: str, out: str, overwrite: bool, validate=None) -> None:
    """Copy a store folder to ``out`` in two phases: a staging folder beside it, checked, then renamed."""
    import os
    import shutil

    import pyarrow.fs as pafs

    from pipeline.publish import staging_dir, swap_into_place

    if os.path.exists(out) and not overwrite:
        _die(f"{os.path.abspath(out)} exists; pass --overwrite to replace it")
    staging = staging_dir(out)
    try:
        pafs.copy_files(source_dir, staging, source_filesystem=source_fs, destination_filesystem=pafs.LocalFileSystem())
        if validate is not None:
            validate(staging)
        swap_into_place(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


@export_app.command("lerobot")
def export_lerobot(
    config: ConfigArg,
    out: Annotated[str, typer.Option(help="dataset root to write (LeRobot v3.0)")],
    include_failed: Annotated[bool, typer.Option("--include-failed", help="also export videos that failed the feasibility check")] = False,
    overwrite: Annotated[bool, typer.Option(help="replace an existing dataset at --out")] = False,
    progress: Annotated[Optional[bool], typer.Option("--progress/--no-progress")] = None,
) -> None:
    """Write the passing trajectories as a LeRobot v3.0 dataset (one episode per video)."""
    from pipeline.status import finished_artifacts
    from workers.export.lerobot import validate_lerobot

    _setup_logging(False)
    loaded, summary = _run_stage_on_top(config, "lerobot", {"include_failed": True} if include_failed else None, progress)
    artifacts = finished_artifacts(loaded, "lerobot").get("_corpus")
    if artifacts is None:
        _die(f"the lerobot stage did not finish; see `compose status {config}`")
    record = artifacts.read_json("export.json") or {}
    if not record.get("exported"):
        reasons = "; ".join(f"{k}: {v}" for k, v in sorted(record.get("skipped", {}).items()))
        _die(f"no video passed the feasibility check, nothing to export ({reasons}); --include-failed exports them anyway")
    try:
        _publish(artifacts.store.fs, artifacts.file("dataset/"), out, overwrite, validate_lerobot)
    except ValueError as exc:
        _die(f"the written dataset failed validation: {exc}")
    for video_id, reason in sorted(record.get("skipped", {}).items()):
        typer.echo(f"skipped {video_id}: {reason}")
    typer.echo(f"wrote {out}: {len(record['exported'])} episodes, {record['total_frames']} frames at {record['fps']} fps")


@export_app.command("mcap")
def export_mcap(
    config: ConfigArg,
    out: Annotated[str, typer.Option(help="folder to write <video_id>.mcap files into")],
    progress: Annotated[Optional[bool], typer.Option("--progress/--no-progress")] = None,
) -> None:
    """Write one Foxglove-ready MCAP file per finished video."""
    import os

    from pipeline.status import finished_artifacts

    _setup_logging(False)
    loaded, _ = _run_stage_on_top(config, "mcap", None, progress)
    found = finished_artifacts(loaded, "mcap")
    if not found:
        _die(f"no video finished the mcap stage; see `compose status {config}`")
    os.makedirs(out, exist_ok=True)
    for video_id, artifacts in sorted(found.items()):
        target = os.path.join(out, f"{video_id}.mcap")
        with open(target + ".tmp", "wb") as f:
            f.write(artifacts.read_bytes("video.mcap"))
        os.replace(target + ".tmp", target)
    typer.echo(f"wrote {len(found)} MCAP files to {out}")


@app.command()
def report(
    config: ConfigArg,
    out: Annotated[str, typer.Option(help="report folder; the page is <out>/index.html")] = "report",
    overwrite: Annotated[bool, typer.Option(help="replace an existing report folder")] = True,
    progress: Annotated[Optional[bool], typer.Option("--progress/--no-progress")] = None,
) -> None:
    """Write a static HTML report: per-video trajectory, alpha and joint-weight plots, verdicts, run status and timings."""
    import os

    from workers.export.html_report import write_report

    _setup_logging(False)
    loaded, _ = _run_stage_on_top(config, "report", None, progress)
    page = write_report(loaded, out, overwrite)
    typer.echo(f"wrote {page}")
    if not os.path.isfile(page):
        raise typer.Exit(1)


DATASET_FORMATS = ("dexycb", "ho3d", "oakink")


@app.command("import")
def import_dataset(
    dataset: Annotated[str, typer.Argument(help="dexycb, ho3d or oakink")],
    src: Annotated[str, typer.Option(help="the dataset's root directory, in its official layout")],
    out: Annotated[str, typer.Option(help="output corpus directory (manifest.csv, videos/, gt/)")],
    limit: Annotated[Optional[int], typer.Option(min=1, help="convert at most this many videos")] = None,
    split: Annotated[str, typer.Option(help="HO-3D split: train or evaluation")] = "train",
) -> None:
    """Convert a public hand-object dataset into a corpus with ground truth that run and eval read."""
    import importlib

    from workers.datasets.gt_corpus import write_gt_corpus

    if dataset not in DATASET_FORMATS:
        _die(f"unknown dataset {dataset!r}; choose one of {', '.join(DATASET_FORMATS)}")
    loader = importlib.import_module(f"workers.datasets.{dataset}")
    options = {"limit": limit, **({"split": split} if dataset == "ho3d" else {})}
    try:
        manifest = write_gt_corpus(out, loader.iter_videos(src, **options), dataset, src)
    except (FileNotFoundError, ValueError) as exc:
        _die(str(exc))
    typer.echo(f"wrote {manifest}")


@app.command()
def stages() -> None:
    """List the stages this installation provides."""
    from pipeline import registry

    for name in registry.available():
        cls = registry.get(name)
        typer.echo(f"{name:<14}{cls.scope:<8}v{cls.version:<4}inputs: {', '.join(cls.inputs) or '(source video)'}")


if __name__ == "__main__":
    app()
