"""report: the per-video figures of the HTML report, and the page itself (``compose export report``).

Outputs: ``trajectory.png`` (translation and rotation over time, ground truth dashed when the corpus
has it, over the frames valid in both and aligned like the metrics: rotations at the first frame,
translations by Umeyama with scale),
``alpha.png`` (alpha over time under frame thumbnails), ``weights.png`` (the 21 joint weights over
time) and ``report.json`` (``VideoReport``: the feasibility verdict, the pose's confidence and the numbers
shown; ARE and ATE over the frames valid in both, as ``compose eval`` scores the full pipeline). Publishing
writes ``index.html`` with the run's status and timings above every finished video's section.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field

from pipeline.artifact import Artifact
from pipeline.corpus import VideoItem
from pipeline.stage import PublishContext, PublishError, Resources, Stage, StageParams, VideoContext
from stages.anchor import ANCHOR_INFO, FINAL
from stages.compose import PAIRS
from stages.decode import FRAMES, VIDEO, read_frames
from stages.feasibility import VERDICT
from workers.formats import AnchorInfo, FeasibilityVerdict, VideoReport, column_array
from workers.geometry.hand import NUM_JOINTS

if TYPE_CHECKING:
    from workers.datasets.gt_corpus import GTPoses

TRAJECTORY_PNG = Artifact("report", "trajectory.png")
ALPHA_PNG = Artifact("report", "alpha.png")
WEIGHTS_PNG = Artifact("report", "weights.png")
VIDEO_REPORT = Artifact("report", "report.json", VideoReport)


class ReportParams(StageParams):
    thumbnails: int = Field(6, ge=0, le=12, description="frame thumbnails above the alpha plot")


def ground_truth_of(video: VideoItem) -> GTPoses | None:
    """The video's ground-truth poses (all its frames), or None when the manifest gives none or it cannot be
    read (the report then shows the estimate alone)."""
    from workers.datasets.gt_corpus import GroundTruth

    if video.gt_uri is None:
        return None
    try:
        return GroundTruth.of(video, "report").poses()
    except (ValueError, OSError):
        return None


class Report(Stage):
    name = "report"
    version = "4"
    inputs = (FRAMES, VIDEO, PAIRS, FINAL, ANCHOR_INFO, VERDICT)
    outputs = (TRAJECTORY_PNG, ALPHA_PNG, WEIGHTS_PNG, VIDEO_REPORT)
    Params = ReportParams
    resources = Resources(num_cpus=0.5)
    params: ReportParams

    def side_inputs(self) -> tuple[str, ...]:
        return ("gt_uri",)

    def process(self, ctx: VideoContext) -> None:
        from scipy.spatial.transform import Rotation

        from workers.compose.confidence import doubtful_causes, summarise
        from workers.evaluation.metrics import align_rotations_first_frame, align_translations, are_deg, ate
        from workers.evaluation.report import matched_frames
        from workers.evaluation.variants import trajectory_from_table
        from workers.export.plots import alpha_png, trajectory_png, weights_png
        from workers.geometry.rotations import quat_to_matrix

        trajectory = ctx.inputs.read_table(FINAL)
        pairs = ctx.inputs.read_table(PAIRS)
        verdict = ctx.inputs.read_json(VERDICT, FeasibilityVerdict)
        time_s = trajectory.column("timestamp_s").to_numpy()
        rotations = quat_to_matrix(column_array(trajectory, "quat_xyzw", (4,)))
        translations = column_array(trajectory, "t_xyz_m", (3,))

        def relative(r: np.ndarray) -> np.ndarray:
            """Roll / pitch / yaw (degrees) of each rotation relative to the first."""
            angles: np.ndarray = Rotation.from_matrix(np.swapaxes(r[:1], -1, -2) @ r).as_euler("xyz", degrees=True)
            return angles

        truth = ground_truth_of(ctx.video)
        matched = None if truth is None else matched_frames(trajectory_from_table(trajectory), truth)
        errors: dict[str, float] = {}
        if truth is not None and matched is not None:
            # The frames valid in both, as `compose eval` scores them: the same ARE and ATE as its full pipeline.
            rows, gt_rows = matched
            gt_r, gt_t = quat_to_matrix(truth.quat_xyzw[gt_rows]), truth.t_xyz_m[gt_rows]
            aligned_r = align_rotations_first_frame(rotations[rows], gt_r)
            aligned_t = align_translations(translations[rows], gt_t)
            errors = {"ARE_deg": are_deg(gt_r, aligned_r), "ATE_m": ate(gt_t, aligned_t)}
            ctx.output.write_bytes(
                TRAJECTORY_PNG, trajectory_png(time_s[rows], aligned_t, relative(aligned_r), gt_t, relative(gt_r))
            )
        else:
            ctx.output.write_bytes(TRAJECTORY_PNG, trajectory_png(time_s, translations, relative(rotations)))

        alpha = pairs.column("alpha").to_numpy()
        frames = read_frames(ctx.inputs)
        picks: list[int] = (
            np.linspace(0, len(time_s) - 1, self.params.thumbnails).round().astype(int).tolist()
            if self.params.thumbnails
            else []
        )
        thumbnails = [(float(time_s[k]), frames.image(int(k))) for k in picks]
        ctx.output.write_bytes(ALPHA_PNG, alpha_png(time_s[:-1], alpha, thumbnails))
        ctx.output.write_bytes(
            WEIGHTS_PNG, weights_png(time_s[:-1], column_array(pairs, "joint_weights", (NUM_JOINTS,)))
        )
        confidence = trajectory.column("confidence").to_numpy()
        share, longest = summarise(confidence)
        doubtful = doubtful_causes(confidence, trajectory.column("confidence_cue").to_pylist())
        ctx.output.write_json(
            VIDEO_REPORT,
            VideoReport(
                video_id=ctx.video.video_id,
                frames=len(trajectory),
                passed=verdict.passed,
                reasons=verdict.reasons,
                mean_alpha=float(alpha.mean()) if len(alpha) else None,
                feasibility=verdict.summary,
                scale=verdict.scale,
                confident_share=round(share, 4),
                longest_confident_frames=longest,
                doubtful_cue=next(iter(doubtful), None),
                camera_moving=ctx.inputs.read_json(ANCHOR_INFO, AnchorInfo).camera_poses,
                **errors,
            ),
        )
        ctx.frames = len(trajectory)

    def publish(self, ctx: PublishContext) -> list[str]:
        from workers.export.html_report import FIGURES, VideoSection, write_report

        if ctx.status is None:
            raise PublishError("the report needs the run's status")
        figures = {"trajectory.png": TRAJECTORY_PNG, "alpha.png": ALPHA_PNG, "weights.png": WEIGHTS_PNG}
        videos = [
            VideoSection(
                video_id,
                slot.read_json(VIDEO_REPORT, VideoReport),
                {name: slot.read_bytes(figures[name]) for name in FIGURES},
            )
            for video_id, slot in sorted(ctx.videos.items())
        ]
        write_report(ctx.staging, ctx.config_path, ctx.store_uri, ctx.status, ctx.runs, videos)
        return [f"wrote the report of {len(videos)} videos: open index.html in the output folder"]
