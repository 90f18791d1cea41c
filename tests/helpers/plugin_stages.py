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

from pipeline.artifact import Artifact
from pipeline.registry import register_stage
from pipeline.stage import CorpusContext, Stage, StageError, StageParams, VideoContext
from stages.decode import FRAMES
from workers.formats import TRAJECTORY_SCHEMA

TALLY_SCHEMA = pa.schema([("frame_index", pa.int32()), ("value", pa.float64())])
SUMMARY_SCHEMA = pa.schema([("video_id", pa.string()), ("total", pa.float64())])
PART1 = Artifact("tally", "part1.parquet", TALLY_SCHEMA)
PART2 = Artifact("tally", "part2.parquet", TALLY_SCHEMA)
SUMMARY = Artifact("tally_summary", "summary.parquet", SUMMARY_SCHEMA)
REPLAYED = Artifact("gt_replay", "trajectory.parquet", TRAJECTORY_SCHEMA)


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
    calls_dir: str | None = Field(
        None, description="overrides COMPOSE_TEST_CALLS (Ray workers do not see later env changes)"
    )
    crash: str | None = Field(None, description="overrides COMPOSE_TEST_CRASH")
    long_frames: int | None = Field(None, description="verdict 'long' above this many frames, else 'short'")
    sleep_s: float = Field(0.0, description="seconds to wait between the two outputs (a slow stage)")


@register_stage
class Tally(Stage):
    """Per-video: one value per decoded frame (its timestamp times ``scale``), written in two files."""

    name = "tally"
    inputs = (FRAMES,)
    outputs = (PART1, PART2)
    Params = TallyParams

    def process(self, ctx: VideoContext) -> None:
        record_call(self.name, ctx.video.video_id, self.params.calls_dir)
        frames = ctx.inputs.read_table(FRAMES, columns=["frame_index", "timestamp_s"])
        values = pc.multiply(frames.column("timestamp_s"), self.params.scale)
        table = pa.table({"frame_index": frames.column("frame_index"), "value": values}, schema=TALLY_SCHEMA)
        ctx.output.write_table(PART1, table)
        time.sleep(self.params.sleep_s)
        crash = crash_requested(ctx.video.video_id, self.params.crash, self.params.calls_dir)
        if crash == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        if crash == "hang":
            time.sleep(600)
        if crash == "raise":
            raise RuntimeError(f"injected failure for {ctx.video.video_id}")
        ctx.output.write_table(PART2, table)
        ctx.frames = table.num_rows
        if self.params.long_frames is not None:
            ctx.verdict = "long" if table.num_rows > self.params.long_frames else "short"


@register_stage
class TallySummary(Stage):
    """Corpus-level: the total of every video's tally."""

    name = "tally_summary"
    scope = "corpus"
    inputs = (PART2,)
    outputs = (SUMMARY,)

    def process_corpus(self, ctx: CorpusContext) -> None:
        record_call(self.name, "_corpus")
        rows = []
        for video_id in (v for v in ctx.video_ids if ctx.has(v, PART2)):
            total = pc.sum(ctx.inputs(video_id).read_table(PART2).column("value")).as_py() or 0.0
            rows.append({"video_id": video_id, "total": total})
        ctx.output.write_table(SUMMARY, pa.Table.from_pylist(rows, schema=SUMMARY_SCHEMA))


class GTReplayParams(StageParams):
    gt_corpus: str = Field(description="ground-truth corpus whose object poses are replayed")


@register_stage
class GTReplay(Stage):
    """Per-video: writes the ground-truth trajectory at the decoded frames, as a perfect tracker would."""

    name = "gt_replay"
    inputs = (FRAMES,)
    outputs = (REPLAYED,)
    Params = GTReplayParams

    def process(self, ctx: VideoContext) -> None:
        import numpy as np

        from workers.datasets.gt_corpus import GroundTruth
        from workers.formats import trajectory_table

        frames = ctx.inputs.read_table(FRAMES, columns=["frame_index", "source_frame_index", "timestamp_s"])
        gt = GroundTruth(os.path.join(self.params.gt_corpus, "gt", ctx.video.video_id)).poses()
        source = frames.column("source_frame_index").to_numpy()
        table = trajectory_table(
            frames.column("frame_index").to_numpy(),
            source,
            frames.column("timestamp_s").to_numpy(),
            gt.quat_xyzw[source],
            gt.t_xyz_m[source],
            np.ones(len(source), bool),
        )
        ctx.output.write_table(REPLAYED, table)


UNLOADABLE = Artifact("unloadable", "out.parquet", TALLY_SCHEMA)


@register_stage
class Unloadable(Stage):
    """A stage whose model can never be loaded: ``setup`` records a call and fails."""

    name = "unloadable"
    inputs = (FRAMES,)
    outputs = (UNLOADABLE,)

    def setup(self) -> None:
        record_call(self.name, "setup")
        raise StageError("no_checkpoint", "cannot load the model 'nowhere/model'; set stages.unloadable.model")

    def process(self, ctx: VideoContext) -> None:
        raise AssertionError("never reached")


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
