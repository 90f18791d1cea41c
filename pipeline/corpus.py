"""Corpus input: which videos a run processes, with their ids, URIs and per-video metadata.

A corpus is either a directory (every video file in it), a glob pattern, or a manifest file
(``.csv``, ``.jsonl`` or ``.parquet``) with a ``uri`` column and the optional columns in
``MANIFEST_COLUMNS``: ``video_id``, ``prompt``, ``fps``, the intrinsics ``fx, fy, cx, cy``,
``depth_uri`` (captured depth), ``gt_uri`` (a folder of ground truth, as ``compose synth`` and
``compose import`` write it) and ``start_time`` (when the first frame was captured: ISO 8601 with a time
zone, such as ``2026-03-01T12:00:00Z``; the MCAP's clock starts there). Relative URIs in a manifest are
relative to the manifest's directory.

Video ids become store path components, so they are restricted to ``[A-Za-z0-9._-]``, may not
start with ``.`` or ``_`` and must be unique. Ids derived from file names are sanitised; ids given
explicitly in a manifest are checked and rejected with a clear error.
"""

from __future__ import annotations

import csv
import glob
import hashlib
import itertools
import json
import math
import os
import re
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

VIDEO_EXTENSIONS = (".mp4", ".mov", ".m4v", ".mkv", ".webm", ".avi")
INTRINSICS_COLUMNS = ("fx", "fy", "cx", "cy")
URI_COLUMNS = ("depth_uri", "gt_uri")
VALUE_COLUMNS = ("start_time",)
"""Manifest values only some stages read (``Stage.side_inputs``): not part of the video's fingerprint."""
MANIFEST_COLUMNS = ("uri", "video_id", "prompt", "fps", *INTRINSICS_COLUMNS, *URI_COLUMNS, *VALUE_COLUMNS)
_ID_OK = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_ID_BAD_CHARS = re.compile(r"[^A-Za-z0-9._-]+")


class CorpusError(ValueError):
    """The corpus specification itself is unusable (as opposed to one bad video in it)."""


@dataclass(frozen=True)
class VideoItem:
    """One video of the corpus. Small: this is what travels between stages and workers."""

    video_id: str
    uri: str
    prompt: str | None = None
    fps: float | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    depth_uri: str | None = None
    gt_uri: str | None = None
    start_time: str | None = None  # ISO 8601, UTC: when the first frame was captured

    @property
    def intrinsics(self) -> tuple[float, float, float, float] | None:
        """(fx, fy, cx, cy) in source pixels, when the manifest gives them."""
        if self.fx is None:
            return None
        return (self.fx, self.fy, self.cx, self.cy)  # type: ignore[return-value]

    @property
    def start_ns(self) -> int:
        """``start_time`` in nanoseconds since the Unix epoch (0 when the manifest does not give it)."""
        if self.start_time is None:
            return 0
        since = datetime.fromisoformat(self.start_time) - datetime(1970, 1, 1, tzinfo=UTC)
        return since // timedelta(microseconds=1) * 1000

    def fingerprint(self, mode: str = "auto") -> dict[str, Any]:
        """Everything about the source that can change a root stage's output: the manifest fields
        plus the video (and depth) file's stamp (``file_stamp``: size and modification time, with a
        content hash in the ``sample`` and ``full`` modes). Ground truth and the start time are not part
        of it: only the stages that read them have them in their keys (``Stage.side_inputs``)."""
        fields = {k: v for k, v in asdict(self).items() if k not in ("gt_uri", *VALUE_COLUMNS)}
        return {**fields, "file": file_stamp(self.uri, mode), "depth_file": file_stamp(self.depth_uri, mode)}

    def side_input(self, column: str) -> dict[str, Any] | None:
        """What a stage reading manifest column ``column`` depends on (None when unset): the fingerprint
        of the file or folder a URI column names, or a value column's value."""
        if column in VALUE_COLUMNS:
            value = getattr(self, column)
            return None if value is None else {"value": value}
        if column not in URI_COLUMNS:
            raise KeyError(
                f"{column!r} is not a manifest side-input column; those are {list(URI_COLUMNS + VALUE_COLUMNS)}"
            )
        uri = getattr(self, column)
        return None if uri is None else {"uri": uri, "stamp": file_stamp(uri)}


FINGERPRINT_MODES = ("auto", "stat", "sample", "full")
SAMPLE_BYTES = 1 << 16


def file_stamp(uri: str | None, mode: str = "stat") -> dict[str, Any] | None:
    """Size and mtime of a file (of every file below a folder), or a marker when it is absent: one
    metadata request (one listing for a folder) on local disks and object stores. ``sample`` adds a
    hash of the file's first and last 64 KiB (two ranged reads: a file replaced by another of the same
    size and time is noticed), ``full`` a hash of all of it; ``auto`` is ``sample`` on object stores,
    where copies do not keep modification times, and ``stat`` on local disks."""
    if uri is None:
        return None
    if mode == "auto":
        mode = "sample" if "://" in uri else "stat"
    try:
        fs, path = pafs.FileSystem.from_uri(uri if "://" in uri else os.path.abspath(uri))
        info = fs.get_file_info(path)
        if info.type == pafs.FileType.Directory:
            found = fs.get_file_info(pafs.FileSelector(path, recursive=True))
            return {
                "files": {
                    f.path[len(path) :].lstrip("/"): [f.size, f.mtime_ns]
                    for f in sorted(found, key=lambda f: f.path)
                    if f.type == pafs.FileType.File
                }
            }
    except (OSError, ValueError) as exc:
        return {"error": str(exc)}
    if info.type == pafs.FileType.NotFound:
        return {"missing": True}
    stamp: dict[str, Any] = {"type": info.type.name, "size": info.size, "mtime_ns": info.mtime_ns}
    if mode in ("sample", "full") and info.type == pafs.FileType.File:
        stamp["sha256"] = _content_hash(fs, path, info.size, whole=mode == "full")
    return stamp


def _content_hash(fs: pafs.FileSystem, path: str, size: int, whole: bool) -> str:
    import hashlib

    digest = hashlib.sha256()
    with fs.open_input_file(path) as f:
        if whole or size <= 2 * SAMPLE_BYTES:
            while chunk := f.read(1 << 20):
                digest.update(chunk)
        else:
            digest.update(f.read(SAMPLE_BYTES))
            f.seek(size - SAMPLE_BYTES)
            digest.update(f.read(SAMPLE_BYTES))
    return digest.hexdigest()


def sanitise_id(raw: str) -> str:
    """Turn a file stem into a valid video id (``"my clip (1)"`` -> ``"my_clip_1"``)."""
    cleaned = _ID_BAD_CHARS.sub("_", raw).strip("._-")
    return cleaned


MAX_ID_LENGTH = 128
"""Ids become folder names in the store; file systems refuse names over 255 bytes."""


def check_id(video_id: str, where: str) -> None:
    if len(video_id) > MAX_ID_LENGTH:
        raise CorpusError(
            f"{where}: video_id {video_id[:40]!r}... is {len(video_id)} characters long; ids become store "
            f"paths, so give it one of at most {MAX_ID_LENGTH} in the manifest's video_id column"
        )
    if not video_id or not _ID_OK.match(video_id) or video_id in (".", ".."):
        raise CorpusError(
            f"{where}: video_id {video_id!r} is not allowed: ids become store paths, so use only "
            "letters, digits, '.', '_' and '-', starting with a letter or digit"
        )


def iter_corpus(spec: str) -> Iterator[VideoItem]:
    """The videos of a corpus as a stream, each row checked as it is read (ids unique is checked by the caller:
    ``load_corpus`` here, ``pipeline.groups`` for the run's driver). Nothing is held but the row being read,
    so a manifest of any size can be walked: a CSV or JSON Lines file is read row by row, a Parquet file
    (or a directory of Parquet shards, read in name order) by record batch, a directory of videos by a
    directory scan."""
    if os.path.isdir(spec):
        shards = sorted(e.path for e in os.scandir(spec) if e.is_file() and e.name.lower().endswith(".parquet"))
        if shards:
            for shard in shards:
                yield from _items_from_manifest(shard, os.path.abspath(spec))
            return
        paths = (e.path for e in os.scandir(spec) if e.name.lower().endswith(VIDEO_EXTENSIONS))
        yield from _items_from_paths(paths, spec)
    elif any(ch in spec for ch in "*?["):
        yield from _items_from_paths(glob.iglob(spec, recursive=True), spec)
    elif os.path.isfile(spec):
        yield from _items_from_manifest(spec)
    else:
        raise CorpusError(
            f"corpus {spec!r} does not exist: give a directory of videos, a glob pattern, a manifest "
            "(.csv, .jsonl, .parquet) with a 'uri' column, or a directory of Parquet manifest shards"
        )


def load_corpus(spec: str) -> list[VideoItem]:
    """The whole corpus as a list sorted by video id, ids checked unique (for commands that need it all; a run's
    driver streams it through ``pipeline.groups`` instead)."""
    items = sorted(iter_corpus(spec), key=lambda v: v.video_id)
    if not items:
        raise CorpusError(f"corpus {spec!r} holds no videos")
    for previous, item in itertools.pairwise(items):
        if previous.video_id == item.video_id:
            raise duplicate_error(spec, item.video_id, [previous.uri, item.uri])
    return items


def duplicate_error(spec: str, video_id: str, uris: list[str]) -> CorpusError:
    return CorpusError(
        f"corpus {spec!r}: duplicate video_id {video_id!r} (from {uris[0]!r} and {uris[1]!r}); give each video "
        "a unique video_id in a manifest"
    )


def _items_from_paths(paths: Iterable[str], spec: str) -> Iterator[VideoItem]:
    for path in paths:
        stem = os.path.splitext(os.path.basename(path))[0]
        video_id = sanitise_id(stem)
        check_id(video_id, f"corpus {spec!r}, file {path!r}")
        yield VideoItem(video_id=video_id, uri=os.path.abspath(path))


MANIFEST_BATCH_ROWS = 1024
"""Rows of a manifest turned into Python objects at a time."""


def _manifest_rows(path: str) -> tuple[list[str], Iterator[dict[str, Any]]]:
    """The manifest's column names and its rows as dicts, read as a stream. CSV cells are read as text
    (a column of digits stays text: ``007`` is not the number 7) and converted where they are used."""
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".csv":
            return _csv_header(path), _csv_rows(path)
        if ext in (".jsonl", ".ndjson"):
            with open(path, encoding="utf-8") as f:
                first = f.readline()
            return sorted(json.loads(first)) if first.strip() else [], _json_lines(path)
        if ext == ".parquet":
            parquet = pq.ParquetFile(path)
            return parquet.schema_arrow.names, _rows(parquet.iter_batches(batch_size=MANIFEST_BATCH_ROWS))
    except (pa.ArrowInvalid, OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CorpusError(f"manifest {path!r} could not be parsed: {exc}") from exc
    raise CorpusError(f"manifest {path!r}: unknown manifest type {ext!r}; use .csv, .jsonl or .parquet")


def _csv_header(path: str) -> list[str]:
    with open(path, newline="", encoding="utf-8") as f:
        return next(csv.reader(f), [])


def _csv_rows(path: str) -> Iterator[dict[str, Any]]:
    """A CSV manifest's rows as dicts of text (Python's reader: it holds one row; pyarrow's streaming reader
    grew by 26 MB over a 2.3 MB manifest)."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            for row_number, row in enumerate(csv.DictReader(f), start=1):
                if None in row:
                    raise CorpusError(f"manifest {path!r}, row {row_number}: more cells than the header has columns")
                yield row
    except (csv.Error, UnicodeDecodeError) as exc:
        raise CorpusError(f"manifest {path!r} could not be parsed: {exc}") from exc


def _rows(batches: Iterable[pa.RecordBatch]) -> Iterator[dict[str, Any]]:
    """The rows of a Parquet manifest's record batches as dicts, ``MANIFEST_BATCH_ROWS`` made at a time."""
    for batch in batches:
        for start in range(0, batch.num_rows, MANIFEST_BATCH_ROWS):
            yield from batch.slice(start, MANIFEST_BATCH_ROWS).to_pylist()


def _json_lines(path: str) -> Iterator[dict[str, Any]]:
    with open(path, encoding="utf-8") as f:
        for line_number, line in enumerate(f, start=1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                raise CorpusError(f"manifest {path!r} could not be parsed: line {line_number}: {exc}") from exc
            if not isinstance(row, dict):
                raise CorpusError(f"manifest {path!r}, line {line_number}: expected a JSON object, got {line[:60]!r}")
            unknown = sorted(set(row) - set(MANIFEST_COLUMNS))
            if unknown:
                where = f"manifest {path!r}, line {line_number}"
                raise CorpusError(f"{where}: unknown column(s) {unknown}; allowed: {list(MANIFEST_COLUMNS)}")
            yield row


def _clean(value: Any) -> Any:
    """An empty cell (null or "") is "not given"; anything else, NaN included, is a value to check."""
    return None if value is None or value == "" else value


def _items_from_manifest(path: str, base: str | None = None) -> Iterator[VideoItem]:
    """``base``: the folder relative URIs are relative to (the manifest's own by default)."""
    columns, rows = _manifest_rows(path)
    unknown = sorted(set(columns) - set(MANIFEST_COLUMNS))
    if unknown:
        raise CorpusError(f"manifest {path!r}: unknown column(s) {unknown}; allowed: {list(MANIFEST_COLUMNS)}")
    if "uri" not in columns:
        raise CorpusError(f"manifest {path!r} has no 'uri' column")
    folder = base or os.path.dirname(os.path.abspath(path))
    try:
        for row_number, row in enumerate(rows, start=1):
            yield _item_from_row(row, f"manifest {path!r}, row {row_number}", folder)
    except (pa.ArrowInvalid, OSError) as exc:
        raise CorpusError(f"manifest {path!r} could not be parsed: {exc}") from exc


def _item_from_row(raw: dict[str, Any], where: str, base: str) -> VideoItem:
    row = {k: _clean(v) for k, v in raw.items()}
    uri = row.get("uri")
    if not uri:
        raise CorpusError(f"{where}: empty 'uri'")
    uri = _resolve(str(uri), base)
    if row.get("video_id") is not None:
        video_id = str(row["video_id"])
    else:
        video_id = sanitise_id(os.path.splitext(os.path.basename(uri))[0])
    check_id(video_id, where)
    given = [c for c in INTRINSICS_COLUMNS if row.get(c) is not None]
    if given and len(given) != len(INTRINSICS_COLUMNS):
        raise CorpusError(f"{where}: intrinsics need all of {list(INTRINSICS_COLUMNS)}, got only {given}")
    fields: dict[str, Any] = {c: _positive(row.get(c), c, where) for c in INTRINSICS_COLUMNS}
    fields.update({c: None if row.get(c) is None else _resolve(str(row[c]), base) for c in URI_COLUMNS})
    prompt = None if row.get("prompt") is None else str(row["prompt"])
    fields["start_time"] = _start_time(row.get("start_time"), where)
    return VideoItem(video_id=video_id, uri=uri, prompt=prompt, fps=_positive(row.get("fps"), "fps", where), **fields)


def _start_time(value: Any, where: str) -> str | None:
    """A manifest's ``start_time`` (ISO 8601 text, or a timestamp a CSV or Parquet reader made of it) as
    ISO 8601 in UTC; a time without a time zone is refused rather than guessed."""
    if value is None:
        return None
    if isinstance(value, datetime):
        moment = value
    else:
        try:
            moment = datetime.fromisoformat(str(value).strip())
        except ValueError:
            raise CorpusError(
                f"{where}: start_time must be an ISO 8601 time such as 2026-03-01T12:00:00Z, got {value!r}"
            ) from None
    if moment.tzinfo is None:
        raise CorpusError(
            f"{where}: start_time {str(value)!r} has no time zone; write it in UTC with a trailing Z "
            "(2026-03-01T12:00:00Z) or with its offset (2026-03-01T13:00:00+01:00)"
        )
    return moment.astimezone(UTC).isoformat().replace("+00:00", "Z")


def _positive(value: Any, column: str, where: str) -> float | None:
    if value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise CorpusError(f"{where}: {column} must be a number, got {value!r}") from None
    if math.isnan(number):
        raise CorpusError(f"{where}: {column} is NaN; leave the cell empty when it is unknown (it is then not used)")
    if not number > 0 or not math.isfinite(number):
        raise CorpusError(f"{where}: {column} must be a positive number, got {value!r}")
    return number


def _resolve(uri: str, base: str) -> str:
    if "://" in uri or os.path.isabs(uri):
        return uri
    return os.path.normpath(os.path.join(base, uri))


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` (0 <= I < N) as ``(I, N)``; a ``ValueError`` saying what is expected otherwise."""
    index, _, count = text.partition("/")
    try:
        shard = (int(index), int(count))
    except ValueError:
        shard = (-1, 0)
    if not 0 <= shard[0] < shard[1]:
        raise ValueError(f"--shard {text!r}: expected I/N with 0 <= I < N, e.g. 0/4 for the first of four shards")
    return shard


def id_hash(video_id: str) -> int:
    """A 64-bit hash of a video id: what shards (``in_shard``) and the driver's buckets (``pipeline.groups``)
    split a corpus by, and what its uniqueness check compares."""
    return int.from_bytes(hashlib.sha256(video_id.encode()).digest()[:8], "big")


def in_shard(video_id: str, shard: tuple[int, int], hashed: int | None = None) -> bool:
    """Whether ``video_id`` (``hashed``: its ``id_hash``, when known) belongs to shard ``(I, N)``: by a hash of
    the id, so every driver that runs one shard of the same corpus agrees without talking to the others,
    whatever the manifest's order."""
    return (id_hash(video_id) if hashed is None else hashed) % shard[1] == shard[0]
