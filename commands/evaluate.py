"""``compose eval``: score a run's (or a folder's) trajectories against ground-truth corpora (the paper's metrics)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline.console import die

if TYPE_CHECKING:
    from workers.evaluation.predictions import PredictedVideo


def predictions_of_run(config_path: str) -> dict[str, PredictedVideo]:
    """A run's trajectories: the final one from the last configured per-video stage that writes a
    ``trajectory.parquet``, the rotation cues from the last one that writes a ``pairs.parquet`` (with
    the trajectory written beside them, which seeds the fixed-alpha variants)."""
    from pipeline.config import load_config
    from pipeline.plan import Plan
    from workers.evaluation.predictions import PredictedVideo

    plan = Plan(load_config(config_path))

    def last_writing(name: str):
        for spec in reversed(plan.graph.video_stages):
            for artifact in spec.cls.outputs:
                if artifact.name == name:
                    return artifact
        return None

    final, pairs = last_writing("trajectory.parquet"), last_writing("pairs.parquet")
    if final is None:
        raise ValueError(f"{config_path}: no configured stage writes trajectory.parquet; nothing to evaluate")
    beside = (
        next((a for a in plan.graph.by_name[pairs.stage].cls.outputs if a.name == "trajectory.parquet"), final)
        if pairs
        else None
    )
    videos = {}
    for video in plan.videos:
        reader = plan.finished_inputs(video, (final,), "compose eval")
        if reader is None:
            continue
        cues = (
            plan.finished_inputs(video, (pairs, beside), "compose eval")
            if pairs is not None and beside is not None
            else None
        )
        videos[video.video_id] = PredictedVideo(
            final=reader.read_table(final),
            pairs=cues.read_table(pairs) if cues and pairs else None,
            pairs_trajectory=cues.read_table(beside) if cues and beside else None,
        )
    if not videos:
        raise FileNotFoundError(f"{config_path}: no video has a finished {final.stage!r} output; run it first")
    return videos


def ground_truth_of(corpus: str) -> dict:
    """Per video the ground-truth poses of a corpus (its ``manifest.csv`` names each video's ``gt_uri``)."""
    from pipeline.corpus import load_corpus
    from workers.datasets.gt_corpus import GroundTruth

    manifest = os.path.join(corpus, "manifest.csv") if os.path.isdir(corpus) else corpus
    if not os.path.isfile(manifest):
        raise FileNotFoundError(
            f"--gt {corpus!r} holds no manifest.csv: give a corpus written by compose synth or compose import"
        )
    return {
        v.video_id: GroundTruth(v.gt_uri, v.video_id).poses() for v in load_corpus(manifest) if v.gt_uri is not None
    }


def evaluate(
    pred: Annotated[str, typer.Option(help="a run config (.yaml) or a directory of <video_id>/trajectory.parquet")],
    gt: Annotated[
        list[str], typer.Option(help="a ground-truth corpus directory; repeat for one column group per dataset")
    ],
    out: Annotated[str | None, typer.Option(help="write the results as JSON here")] = None,
) -> None:
    """Score trajectories against ground truth: RRE, RTE, ARE, ATE, TCC per method variant and dataset."""
    import json

    from pipeline.corpus import CorpusError
    from workers.datasets.gt_corpus import dataset_name
    from workers.evaluation.predictions import load_prediction_dir
    from workers.evaluation.report import evaluate as run_evaluation

    try:
        if os.path.isfile(pred) and pred.endswith((".yaml", ".yml")):
            predictions = predictions_of_run(pred)
        elif os.path.isdir(pred):
            predictions = load_prediction_dir(pred)
        else:
            raise FileNotFoundError(f"--pred {pred!r} is neither a run config (.yaml) nor a prediction directory")
        report = run_evaluation(predictions, {dataset_name(corpus): ground_truth_of(corpus) for corpus in gt})
    except (FileNotFoundError, ValueError, CorpusError) as exc:
        die(str(exc))
    typer.echo(report.render())
    if out:
        with open(out, "w") as f:
            json.dump(report.to_json(), f, indent=2)
        typer.echo(f"wrote {out}")
    if not report.datasets:
        raise typer.Exit(1)
