"""Two cheap per-video stages for ``bench/scale.py``: the engine's own cost per video, with no decoding.

``scale_source`` reads nothing but the video's manifest row (a root stage, keyed by the source file's
fingerprint) and writes one row; ``scale_step`` reads it and writes one row. Loaded as a plugin
(``plugins: [scale_stages]`` with this folder on ``PYTHONPATH``).
"""

from __future__ import annotations

import pyarrow as pa

from pipeline.artifact import Artifact
from pipeline.registry import register_stage
from pipeline.stage import Stage, VideoContext

ROW = pa.schema([("video_id", pa.string()), ("value", pa.int64())])
SOURCE = Artifact("scale_source", "row.parquet", ROW)
STEP = Artifact("scale_step", "row.parquet", ROW)


@register_stage
class ScaleSource(Stage):
    """One row per video: its id and the length of its URI."""

    name = "scale_source"
    inputs = ()
    outputs = (SOURCE,)

    def process(self, ctx: VideoContext) -> None:
        ctx.output.write_table(SOURCE, pa.table({"video_id": [ctx.video.video_id], "value": [len(ctx.video.uri)]}))


@register_stage
class ScaleStep(Stage):
    """The previous stage's row, its value doubled."""

    name = "scale_step"
    inputs = (SOURCE,)
    outputs = (STEP,)

    def process(self, ctx: VideoContext) -> None:
        row = ctx.inputs.read_table(SOURCE)
        ctx.output.write_table(STEP, pa.table({"video_id": row["video_id"], "value": [2 * row["value"][0].as_py()]}))
