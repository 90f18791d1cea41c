"""catalog: one table describing every decoded video of the corpus (a corpus-level stage).

``catalog.parquet`` has the schema of decode's ``video.parquet``, one row per video that decoded,
sorted by video id: the index that exports, reports and users start from.
"""

from __future__ import annotations

import pyarrow as pa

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
        ids = sorted(v.video_id for v in ctx.videos if ctx.has(v.video_id, VIDEO))
        tables = [ctx.inputs(video_id).read_table(VIDEO) for video_id in ids]
        table = pa.concat_tables(tables) if tables else VIDEO_SCHEMA.empty_table()
        ctx.output.write_table(CATALOG, table.cast(VIDEO_SCHEMA))
