"""Corpus input: directories, globs and manifests; ids that could escape the store are refused."""

from __future__ import annotations

import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.corpus import CorpusError, load_corpus, sanitise_id

from conftest import write_manifest


def test_directory_corpus_sanitises_file_names(tmp_path):
    (tmp_path / "my clip (1).mp4").write_bytes(b"x")
    (tmp_path / "b.MOV").write_bytes(b"x")
    (tmp_path / "notes.txt").write_text("ignored")
    items = load_corpus(str(tmp_path))
    assert [i.video_id for i in items] == ["b", "my_clip_1"]


def test_glob_corpus(tmp_path):
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / f"{sub}1.mp4").write_bytes(b"x")
    assert [i.video_id for i in load_corpus(str(tmp_path / "*" / "*.mp4"))] == ["a1", "b1"]


@pytest.mark.parametrize("video_id", ["..", "../escape", "a/b", "/abs", "_corpus", ".hidden", "sp ace"])
def test_manifest_ids_that_could_escape_the_store_are_rejected(tmp_path, video_id):
    manifest = write_manifest(tmp_path / "m.csv", [{"uri": "x.mp4", "video_id": video_id}])
    with pytest.raises(CorpusError, match="is not allowed"):
        load_corpus(str(manifest))


def test_empty_id_from_a_file_name_is_rejected(tmp_path):
    (tmp_path / "___.mp4").write_bytes(b"x")
    with pytest.raises(CorpusError, match="is not allowed"):
        load_corpus(str(tmp_path))


def test_duplicate_ids_are_rejected(tmp_path):
    manifest = write_manifest(tmp_path / "m.csv", [{"uri": "a/x.mp4"}, {"uri": "b/x.mp4"}])
    with pytest.raises(CorpusError, match="duplicate video_id 'x'"):
        load_corpus(str(manifest))


def test_manifest_formats_agree(tmp_path):
    rows = [
        {
            "uri": "clips/a.mp4",
            "video_id": "a",
            "prompt": "pick up the mug",
            "fps": 30.0,
            "fx": 500.0,
            "fy": 500.0,
            "cx": 320.0,
            "cy": 240.0,
            "start_time": "2026-03-01T13:00:00.5+01:00",
        },
        {
            "uri": "s3://bucket/b.mp4",
            "video_id": "b",
            "prompt": None,
            "fps": None,
            "fx": None,
            "fy": None,
            "cx": None,
            "cy": None,
            "start_time": None,
        },
    ]
    csv_path = write_manifest(tmp_path / "m.csv", [{k: ("" if v is None else v) for k, v in r.items()} for r in rows])
    jsonl = tmp_path / "m.jsonl"
    jsonl.write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    parquet = tmp_path / "m.parquet"
    pq.write_table(pa.Table.from_pylist(rows), parquet)
    loaded = [load_corpus(str(p)) for p in (csv_path, jsonl, parquet)]
    assert loaded[0] == loaded[1] == loaded[2]
    a, b = loaded[0]
    assert a.uri == str(tmp_path / "clips" / "a.mp4") and a.intrinsics == (500.0, 500.0, 320.0, 240.0)
    assert a.prompt == "pick up the mug" and a.fps == 30.0
    assert b.uri == "s3://bucket/b.mp4" and b.intrinsics is None and b.prompt is None
    assert a.start_time == "2026-03-01T12:00:00.500000Z" and b.start_time is None
    assert a.start_ns == 1772366400_500000000 and b.start_ns == 0
    assert a.side_input("start_time") == {"value": a.start_time} and b.side_input("start_time") is None


@pytest.mark.parametrize(
    "row, message",
    [
        ({"uri": "a.mp4", "promt": "typo"}, r"unknown column\(s\) \['promt'\]"),
        ({"uri": "a.mp4", "fx": 500.0}, "intrinsics need all of"),
        ({"uri": "a.mp4", "fps": -3}, "fps must be a positive number"),
        ({"uri": "a.mp4", "fps": "fast"}, "fps must be a number"),
        ({"uri": ""}, "empty 'uri'"),
        ({"uri": "a.mp4", "start_time": "2026-03-01T12:00:00"}, "start_time .* has no time zone"),
        ({"uri": "a.mp4", "start_time": "noon"}, "start_time must be an ISO 8601 time"),
    ],
)
def test_bad_manifest_rows(tmp_path, row, message):
    manifest = write_manifest(tmp_path / "m.csv", [row])
    with pytest.raises(CorpusError, match=message):
        load_corpus(str(manifest))


def test_missing_corpus(tmp_path):
    with pytest.raises(CorpusError, match="does not exist"):
        load_corpus(str(tmp_path / "nothing_here"))


def test_sanitise_id():
    assert sanitise_id("  Hello World!.v2 ") == "Hello_World_.v2"


def test_nan_intrinsics_in_a_parquet_manifest_are_an_error_not_the_default_camera(tmp_path):
    """A NaN is not an empty cell: it used to fall back silently to the default field of view."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    nan = float("nan")
    pq.write_table(
        pa.table({"uri": ["a.mp4"], "fx": [nan], "fy": [nan], "cx": [nan], "cy": [nan]}), tmp_path / "m.parquet"
    )
    with pytest.raises(CorpusError, match="fx is NaN; leave the cell empty when it is unknown"):
        load_corpus(str(tmp_path / "m.parquet"))


def test_csv_cells_are_read_as_text_so_an_id_of_digits_keeps_its_zeros(tmp_path):
    manifest = write_manifest(tmp_path / "m.csv", [{"uri": "a.mp4", "video_id": "007", "fps": "30"}])
    (item,) = load_corpus(str(manifest))
    assert item.video_id == "007" and item.fps == 30.0


def test_a_directory_of_parquet_shards_is_one_manifest(tmp_path):
    shards = tmp_path / "manifest"
    shards.mkdir()
    pq.write_table(pa.Table.from_pylist([{"uri": "clips/b.mp4"}, {"uri": "clips/c.mp4"}]), shards / "part-1.parquet")
    pq.write_table(pa.Table.from_pylist([{"uri": "clips/a.mp4", "fps": 25.0}]), shards / "part-0.parquet")
    items = load_corpus(str(shards))
    assert [i.video_id for i in items] == ["a", "b", "c"]
    assert items[0].uri == str(shards / "clips" / "a.mp4") and items[0].fps == 25.0


def test_a_malformed_json_lines_row_is_named_by_its_line(tmp_path):
    manifest = tmp_path / "m.jsonl"
    manifest.write_text('{"uri": "a.mp4"}\n{"uri": "b.mp4"\n')
    with pytest.raises(CorpusError, match="could not be parsed: line 2"):
        load_corpus(str(manifest))
    manifest.write_text('{"uri": "a.mp4"}\n{"uri": "b.mp4", "promt": "x"}\n')
    with pytest.raises(CorpusError, match=r"line 2: unknown column\(s\) \['promt'\]"):
        load_corpus(str(manifest))
    manifest.write_text('{"uri": "a.mp4"}\n["b.mp4"]\n')
    with pytest.raises(CorpusError, match="line 2: expected a JSON object"):
        load_corpus(str(manifest))


def test_a_manifest_that_is_not_utf8_text_is_refused_by_name(tmp_path):
    manifest = tmp_path / "m.csv"
    manifest.write_bytes(b"uri\n\xff\xfe\x00clip.mp4\n")
    with pytest.raises(CorpusError, match=r"m\.csv' could not be parsed"):
        load_corpus(str(manifest))


def test_a_csv_row_with_more_cells_than_the_header_is_named(tmp_path):
    manifest = tmp_path / "m.csv"
    manifest.write_text("uri,prompt\na.mp4,pick\nb.mp4,pick,up the mug\n")
    with pytest.raises(CorpusError, match="row 2: more cells than the header has columns"):
        load_corpus(str(manifest))
