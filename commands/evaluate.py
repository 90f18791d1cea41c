"""``compose eval``: score a run's (or a folder's) trajectories against ground-truth corpora (the paper's metrics)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline.console import OverwriteOption, die, refuse_existing

if TYPE_CHECKING:
    from workers.evaluation.predictions import PredictedVideo
    from workers.evaluation.report import TruthSet


def predictions_of_run(config_path: str) -> dict[str, PredictedVideo]:
    """A run's trajectories: the final one from the last configured per-video stage that writes a
    ``trajectory.parquet``, the rotation cues from the last one that writes a ``pairs.parquet`` (with the
    trajectory and the translations written beside them, which seed the other variants)."""
    from pipeline.config import load_config
    from pipeline.plan import Plan
    from workers.evaluation.predictions import PredictedVideo

    plan = Plan(load_config(config_path))

    def written(name: str, stage: str | None = None):
        for spec in reversed(plan.graph.video_stages):
            for artifact in spec.cls.outputs:
                if artifact.name == name and stage in (None, spec.name):
                    return artifact
        return None

    final, pairs = written("trajectory.parquet"), written("pairs.parquet")
    if final is None:
        raise ValueError(f"{config_path}: no configured stage writes trajectory.parquet; nothing to evaluate")
    beside = (written("trajectory.parquet", pairs.stage) or final) if pairs else None
    translation = written("translation.parquet", pairs.stage) if pairs else None
    videos = {}
    for video in plan.videos:
        reader = plan.finished_inputs(video, (final,), "compose eval")
        if reader is None:
            continue
        cue_artifacts = tuple(a for a in (pairs, beside, translation) if a is not None)
        cues = plan.finished_inputs(video, cue_artifacts, "compose eval") if cue_artifacts else None
        videos[video.video_id] = PredictedVideo(
            final=reader.read_table(final),
            pairs=cues.read_table(pairs) if cues and pairs else None,
            pairs_trajectory=cues.read_table(beside) if cues and beside else None,
            translation=cues.read_table(translation) if cues and translation else None,
        )
    if not videos:
        raise FileNotFoundError(f"{config_path}: no video has a finished {final.stage!r} output; run it first")
    return videos


def predictions_of(source: str) -> dict[str, PredictedVideo]:
    """A run config (.yaml) or a prediction directory."""
    from workers.evaluation.predictions import load_prediction_dir

    if os.path.isfile(source) and source.endswith((".yaml", ".yml")):
        return predictions_of_run(source)
    if os.path.isdir(source):
        return load_prediction_dir(source)
    raise FileNotFoundError(f"{source!r} is neither a run config (.yaml) nor a prediction directory")


def ground_truth_of(corpus: str) -> TruthSet:
    """A corpus's ground truth (its ``manifest.csv`` names each video's ``gt_uri``) and each video's object
    family (the object phrase of its prompt)."""
    from pipeline.corpus import load_corpus
    from workers.datasets.gt_corpus import GroundTruth
    from workers.evaluation.report import TruthSet
    from workers.prompts import object_phrase

    manifest = os.path.join(corpus, "manifest.csv") if os.path.isdir(corpus) else corpus
    if not os.path.isfile(manifest):
        raise FileNotFoundError(
            f"{corpus!r} holds no manifest.csv: give a corpus written by compose synth or compose import"
        )
    videos = [v for v in load_corpus(manifest) if v.gt_uri is not None]
    return TruthSet(
        poses={v.video_id: GroundTruth(v.gt_uri, v.video_id).poses() for v in videos},
        families={v.video_id: object_phrase(v.prompt) or "unknown" for v in videos},
    )


def evaluate(
    pred: Annotated[str, typer.Option(help="a run config (.yaml) or a directory of <video_id>/trajectory.parquet")],
    gt: Annotated[
        list[str], typer.Option(help="a ground-truth corpus directory; repeat for one column group per dataset")
    ],
    select_pred: Annotated[
        list[str] | None,
        typer.Option(help="selection corpus run (config or directory) that chooses the constant-alpha row; repeatable"),
    ] = None,
    select_gt: Annotated[
        list[str] | None, typer.Option(help="its ground-truth corpus, one per --select-pred, in the same order")
    ] = None,
    out: Annotated[str | None, typer.Option(help="write the results as JSON here")] = None,
    overwrite: OverwriteOption = False,
) -> None:
    """Score trajectories against ground truth: RRE, RTE, ARE, ATE, TCC per method variant and dataset,
    per-clip paired comparisons with bootstrap intervals, and a per-object-family breakdown."""
    import json

    from pipeline.corpus import CorpusError
    from workers.datasets.gt_corpus import dataset_name
    from workers.evaluation.report import evaluate as run_evaluation
    from workers.evaluation.report import select_constant_alpha

    if out:
        refuse_existing(out, overwrite)
    if len(select_pred or []) != len(select_gt or []):
        die("--select-pred and --select-gt go together: each selection run with its ground truth")
    try:
        alpha = None
        if select_pred and select_gt:
            selection = [(predictions_of(p), ground_truth_of(g)) for p, g in zip(select_pred, select_gt)]
            alpha = select_constant_alpha(selection)
            chosen_on = ", ".join(select_gt)
            typer.echo(
                f"constant alpha {alpha:.1f}, chosen on {chosen_on} (lowest mean ARE over alpha = 0, 0.1, ..., 1)"
            )
        report = run_evaluation(
            predictions_of(pred), {dataset_name(corpus): ground_truth_of(corpus) for corpus in gt}, alpha
        )
    except (FileNotFoundError, ValueError, CorpusError) as exc:
        die(str(exc))
    typer.echo(report.render())
    if out:
        with open(out, "w") as f:
            json.dump(report.to_json(), f, indent=2)
        typer.echo(f"wrote {out}")
    if not report.datasets:
        raise typer.Exit(1)
