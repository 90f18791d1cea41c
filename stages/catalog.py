"""catalog: one table describing every decoded video of the corpus (a corpus-level stage).

``catalog.parquet`` has the schema of decode's ``video.parquet``, one row per video that decoded,
sorted by video id: the index that exports, reports and users start from.
"""

from __future__ import annotations

import pyarrow as pa

from pipeline.stage import CorpusContext, Resources, Stage
from stages.decode import VIDEO_SCHEMA


class Catalog(Stage):
    name = "catalog"
    version = "1"
    scope = "corpus"
    inputs = ("decode",)
    outputs = {"catalog.parquet": VIDEO_SCHEMA}
    resources = Resources(num_cpus=0.25)

    def process_corpus(self, ctx: CorpusContext) -> None:
        decoded = ctx.inputs["decode"]
        tables = [decoded[video_id].read_table("video.parquet") for video_id in sorted(decoded)]
        table = pa.concat_tables(tables) if tables else VIDEO_SCHEMA.empty_table()
        ctx.output.write_table("catalog.parquet", table.cast(VIDEO_SCHEMA))
