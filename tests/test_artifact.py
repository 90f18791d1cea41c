"""Artifact directories: a corpus-level table written as a stream of per-video parts."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.artifact import Artifact, ArtifactDir
from pipeline.store import Store

SCHEMA = pa.schema([("video_id", pa.string()), ("frames", pa.int64())])
TABLE = Artifact("catalog", "catalog.parquet", SCHEMA)


def parts(count: int):
    for k in range(count):
        yield pa.table({"video_id": [f"v{k:05d}"], "frames": [k]}, schema=SCHEMA)


@pytest.mark.parametrize("where", ["local", "s3"])
def test_a_streamed_table_is_written_in_bounded_row_groups_and_reads_back_whole(where, tmp_path, request):
    """2,500 one-row parts in row groups of 1,000: three row groups, every row in order, on a local disk and on
    an S3-compatible server."""
    uri = str(tmp_path / "store") if where == "local" else request.getfixturevalue("s3_store")[0]
    store = Store(uri)
    store.ensure_dir(store.root + "/catalog/_corpus")
    out = ArtifactDir(store, store.root + "/catalog/_corpus", "catalog", (TABLE,))
    assert out.write_tables(TABLE, parts(2500), group_rows=1000) == 2500
    with store.fs.open_input_file(out.file(TABLE)) as f:
        meta = pq.ParquetFile(f).metadata
    assert [meta.row_group(g).num_rows for g in range(meta.num_row_groups)] == [1000, 1000, 500]
    table = out.read_table(TABLE)
    assert table.schema.equals(SCHEMA) and table.column("frames").to_pylist() == list(range(2500))


def test_an_empty_stream_writes_an_empty_table_and_a_wrong_part_is_refused(tmp_path):
    store = Store(str(tmp_path / "store"))
    out = ArtifactDir(store, str(tmp_path / "store" / "catalog"), "catalog", (TABLE,))
    store.ensure_dir(out.path)
    assert out.write_tables(TABLE, iter(())) == 0
    assert out.read_table(TABLE).num_rows == 0 and out.read_table(TABLE).schema.equals(SCHEMA)
    wrong = pa.table({"video_id": ["v"], "frames": [1.5]})
    with pytest.raises(TypeError, match=r"wrote a part of catalog/catalog\.parquet with schema"):
        out.write_tables(TABLE, [*parts(2), wrong])
