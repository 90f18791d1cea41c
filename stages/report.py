"""report: the per-video figures of the HTML report (``compose report CONFIG`` assembles the page).

Outputs: ``trajectory.png`` (translation and rotation over time, ground truth dashed when the corpus
has it, aligned like the metrics: rotations at the first frame, translations by Umeyama with scale),
``alpha.png`` (alpha over time under frame thumbnails), ``weights.png`` (the 21 joint weights over
time) and ``report.json`` (the feasibility verdict and the numbers shown).
"""

from __future__ import annotations

import os

import numpy as np
from pydantic import Field

from pipeline.stage import Resources, Stage, StageParams, VideoContext


class ReportParams(StageParams):
    thumbnails: int = Field(6, ge=0, le=12, description="frame thumbnails above the alpha plot")


def ground_truth_for(video_uri: str, video_id: str, source_frames: np.ndarray):
    """(rotations, translations) of the ground truth at the given source frames, or None without any.

    The corpus is the folder above the video's ``videos/`` folder (the layout ``compose synth`` and
    ``compose import`` write).
    """
    from workers.datasets.gt_corpus import gt_poses_at
    from workers.geometry.rotations import quat_to_matrix

    corpus_dir = os.path.dirname(os.path.dirname(video_uri))
    if not os.path.isfile(os.path.join(corpus_dir, "gt", video_id, "object_pose.parquet")):
        return None
    try:
        poses = gt_poses_at(corpus_dir, video_id, source_frames)
    except ValueError:
        return None
    return quat_to_matrix(poses.quat_xyzw), poses.t_xyz_m


class Report(Stage):
    name = "report"
    version = "1"
    inputs = ("decode", "compose", "anchor", "feasibility")
    outputs = {"trajectory.png": None, "alpha.png": None, "weights.png": None, "report.json": None}
    Params = ReportParams
    resources = Resources(num_cpus=0.5)
    params: ReportParams

    def process(self, ctx: VideoContext) -> None:
        from scipy.spatial.transform import Rotation

        from stages.decode import read_frames_rgb
        from workers.evaluation.metrics import align_rotations_first_frame, align_translations, are_deg, ate
        from workers.export.plots import alpha_png, trajectory_png, weights_png
        from workers.geometry.rotations import quat_to_matrix
        from workers.tables import NUM_JOINTS, column_array

        trajectory = ctx.inputs["anchor"].read_table("trajectory.parquet")
        pairs = ctx.inputs["compose"].read_table("pairs.parquet")
        verdict = ctx.inputs["feasibility"].read_json("feasibility.json") or {}
        time_s = trajectory.column("timestamp_s").to_numpy()
        rotations = quat_to_matrix(column_array(trajectory, "quat_xyzw", (4,)))
        translations = column_array(trajectory, "t_xyz_m", (3,))
        relative = lambda r: Rotation.from_matrix(np.swapaxes(r[:1], -1, -2) @ r).as_euler("xyz", degrees=True)  # noqa: E731
        gt = ground_truth_for(ctx.video.uri, ctx.video.video_id, trajectory.column("source_frame_index").to_numpy())
        numbers = {}
        if gt is not None:
            gt_r, gt_t = gt
            aligned_r = align_rotations_first_frame(rotations, gt_r)
            aligned_t = align_translations(translations, gt_t)
            numbers = {"ARE_deg": are_deg(gt_r, aligned_r), "ATE_m": ate(gt_t, aligned_t)}
            ctx.output.write_bytes("trajectory.png", trajectory_png(time_s, aligned_t, relative(aligned_r), gt_t, relative(gt_r)))
        else:
            ctx.output.write_bytes("trajectory.png", trajectory_png(time_s, translations, relative(rotations)))

        alpha = pairs.column("alpha").to_numpy()
        pair_time = time_s[:-1]
        picks = np.linspace(0, len(time_s) - 1, self.params.thumbnails).round().astype(int) if self.params.thumbnails else []
        frames = read_frames_rgb(ctx.inputs["decode"], [int(k) for k in picks]) if len(picks) else []
        ctx.output.write_bytes("alpha.png", alpha_png(pair_time, alpha, [(time_s[k], f) for k, f in zip(picks, frames)]))
        ctx.output.write_bytes("weights.png", weights_png(pair_time, column_array(pairs, "joint_weights", (NUM_JOINTS,))))
        ctx.output.write_json("report.json", {
            "video_id": ctx.video.video_id, "frames": len(trajectory), "passed": verdict.get("passed"),
            "reasons": verdict.get("reasons", []), "mean_alpha": float(alpha.mean()) if len(alpha) else None,
            "feasibility": verdict.get("summary", {}), "scale": verdict.get("scale"), **numbers})
        ctx.frames = len(trajectory)
