"""Stages used only by the tests: they count their calls and can fail or die mid-write on demand.

Environment variables (read at call time, so a subprocess run can be steered too):
``COMPOSE_TEST_CALLS``  a directory; every call appends one line ``<stage> <video_id>`` to ``calls.log``
``COMPOSE_TEST_CRASH``  comma-separated ``<mode>:<video_id>``, mode ``raise`` (exception), ``kill`` (SIGKILL of
                        the process), ``kill_once`` (only the first attempt) or ``hang``, triggered after half
                        of the output was written
"""

from __future__ import annotations

import os
import signal
import time

import pyarrow as pa
import pyarrow.compute as pc
from pydantic import Field

from pipeline.registry import register_stage
from pipeline.stage import CorpusContext, Stage, StageParams, VideoContext

TALLY_SCHEMA = pa.schema([("frame_index", pa.int32()), ("value", pa.float64())])
SUMMARY_SCHEMA = pa.schema([("video_id", pa.string()), ("total", pa.float64())])


def record_call(stage: str, video_id: str, folder: str | None = None) -> None:
    folder = folder or os.environ.get("COMPOSE_TEST_CALLS")
    if folder:
        with open(os.path.join(folder, "calls.log"), "a") as f:
            f.write(f"{stage} {video_id}\n")


def read_calls(folder) -> list[tuple[str, str]]:
    path = os.path.join(folder, "calls.log")
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [tuple(line.split()) for line in f if line.strip()]


class TallyParams(StageParams):
    scale: float = Field(1.0, description="multiplier on every value")
    calls_dir: str | None = Field(None, description="overrides COMPOSE_TEST_CALLS (Ray workers do not see later env changes)")
    crash: str | None = Field(None, description="overrides COMPOSE_TEST_CRASH")


@register_stage
class Tally(Stage):
    """Per-video: one value per decoded frame (its timestamp times ``scale``), written in two files."""

    name = "tally"
    inputs = ("decode",)
    outputs = {"part1.parquet": TALLY_SCHEMA, "part2.parquet": TALLY_SCHEMA}
    Params = TallyParams

    def process(self, ctx: VideoContext) -> None:
        record_call(self.name, ctx.video.video_id, self.params.calls_dir)
        frames = ctx.inputs["decode"].read_table("frames.parquet", columns=["frame_index", "timestamp_s"])
        values = pc.multiply(frames.column("timestamp_s"), self.params.scale)
        table = pa.table({"frame_index": frames.column("frame_index"), "value": values}, schema=TALLY_SCHEMA)
        ctx.output.write_table("part1.parquet", table)
        crash = crash_requested(ctx.video.video_id, self.params.crash, self.params.calls_dir)
        if crash == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        if crash == "hang":
            time.sleep(600)
        if crash == "raise":
            raise RuntimeError(f"injected failure for {ctx.video.video_id}")
        ctx.output.write_table("part2.parquet", table)
        ctx.frames = table.num_rows


@register_stage
class TallySummary(Stage):
    """Corpus-level: the total of every video's tally."""

    name = "tally_summary"
    scope = "corpus"
    inputs = ("tally",)
    outputs = {"summary.parquet": SUMMARY_SCHEMA}

    def process_corpus(self, ctx: CorpusContext) -> None:
        record_call(self.name, "_corpus")
        rows = []
        for video_id, artifacts in sorted(ctx.inputs["tally"].items()):
            total = pc.sum(artifacts.read_table("part2.parquet").column("value")).as_py() or 0.0
            rows.append({"video_id": video_id, "total": total})
        ctx.output.write_table("summary.parquet", pa.Table.from_pylist(rows, schema=SUMMARY_SCHEMA))


class GTReplayParams(StageParams):
    gt_corpus: str = Field(description="ground-truth corpus whose object poses are replayed")


@register_stage
class GTReplay(Stage):
    """Per-video: writes the ground-truth trajectory at the decoded frames, as a perfect tracker would."""

    name = "gt_replay"
    inputs = ("decode",)
    Params = GTReplayParams

    from workers.tables import TRAJECTORY_SCHEMA as _schema

    outputs = {"trajectory.parquet": _schema}

    def process(self, ctx: VideoContext) -> None:
        import numpy as np

        from workers.datasets.gt_corpus import read_gt_poses
        from workers.tables import trajectory_table

        frames = ctx.inputs["decode"].read_table("frames.parquet", columns=["frame_index", "source_frame_index", "timestamp_s"])
        gt = read_gt_poses(self.params.gt_corpus, ctx.video.video_id)
        source = frames.column("source_frame_index").to_numpy()
        table = trajectory_table(frames.column("frame_index").to_numpy(), source, frames.column("timestamp_s").to_numpy(),
                                 gt.quat_xyzw[source], gt.t_xyz_m[source], np.ones(len(source), bool))
        ctx.output.write_table("trajectory.parquet", table)


def crash_requested(video_id: str, spec: str | None = None, calls_dir: str | None = None) -> str | None:
    """The crash mode asked for this video: ``raise``, ``kill``, ``kill_once`` or ``hang``, or None.

    ``kill_once`` kills only the first attempt (a marker file in ``COMPOSE_TEST_CALLS`` remembers it).
    """
    for item in (spec or os.environ.get("COMPOSE_TEST_CRASH", "")).split(","):
        mode, _, target = item.partition(":")
        if target != video_id:
            continue
        if mode == "kill_once":
            marker = os.path.join(calls_dir or os.environ["COMPOSE_TEST_CALLS"], f"killed-{video_id}")
            if os.path.exists(marker):
                return None
            open(marker, "w").close()
            return "kill"
        return mode
    return None
