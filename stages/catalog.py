"""catalog: one table describing every decoded video of the corpus (a corpus-level stage).

``catalog.parquet`` has the schema of decode's ``video.parquet``, one row per video that decoded,
sorted by video id: the index that exports, reports and users start from. It is written as a stream,
one video's row after another in row groups of 65,536, so a million-video catalog never sits in memory.
"""

from __future__ import annotations

from pipeline.artifact import Artifact
from pipeline.stage import CorpusContext, Resources, Stage
from stages.decode import VIDEO
from workers.formats import VIDEO_SCHEMA

CATALOG = Artifact("catalog", "catalog.parquet", VIDEO_SCHEMA)


class Catalog(Stage):
    name = "catalog"
    version = "1"
    scope = "corpus"
    inputs = (VIDEO,)
    outputs = (CATALOG,)
    resources = Resources(num_cpus=0.25)

    def process_corpus(self, ctx: CorpusContext) -> None:
        ids = [video_id for video_id in ctx.video_ids if ctx.has(video_id, VIDEO)]
        ctx.output.write_tables(
            CATALOG, (ctx.inputs(video_id).read_table(VIDEO).cast(VIDEO_SCHEMA) for video_id in ids)
        )
