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

import glob
import hashlib
import math
import os
import re
from dataclasses import asdict, dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.fs as pafs
import pyarrow.json as pajson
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


def load_corpus(spec: str) -> list[VideoItem]:
    """Read a corpus from a directory, a glob pattern or a manifest file; sorted by video id."""
    if os.path.isdir(spec):
        paths = [os.path.join(spec, n) for n in os.listdir(spec) if n.lower().endswith(VIDEO_EXTENSIONS)]
        items = _items_from_paths(sorted(paths), spec)
    elif any(ch in spec for ch in "*?["):
        items = _items_from_paths(sorted(glob.glob(spec, recursive=True)), spec)
    elif os.path.isfile(spec):
        items = _items_from_manifest(spec)
    else:
        raise CorpusError(
            f"corpus {spec!r} does not exist: give a directory of videos, a glob pattern, or a "
            "manifest (.csv, .jsonl, .parquet) with a 'uri' column"
        )
    if not items:
        raise CorpusError(f"corpus {spec!r} holds no videos")
    _check_unique(items, spec)
    return sorted(items, key=lambda v: v.video_id)


def _items_from_paths(paths: list[str], spec: str) -> list[VideoItem]:
    items = []
    for path in paths:
        stem = os.path.splitext(os.path.basename(path))[0]
        video_id = sanitise_id(stem)
        check_id(video_id, f"corpus {spec!r}, file {path!r}")
        items.append(VideoItem(video_id=video_id, uri=os.path.abspath(path)))
    return items


def _read_manifest_table(path: str) -> pa.Table:
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".csv":
            return pacsv.read_csv(path)
        if ext in (".jsonl", ".ndjson"):
            return pajson.read_json(path)
        if ext == ".parquet":
            return pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise CorpusError(f"manifest {path!r} could not be parsed: {exc}") from exc
    raise CorpusError(f"manifest {path!r}: unknown manifest type {ext!r}; use .csv, .jsonl or .parquet")


def _clean(value: Any) -> Any:
    """An empty cell (null or "") is "not given"; anything else, NaN included, is a value to check."""
    return None if value is None or value == "" else value


def _items_from_manifest(path: str) -> list[VideoItem]:
    table = _read_manifest_table(path)
    columns = set(table.column_names)
    unknown = sorted(columns - set(MANIFEST_COLUMNS))
    if unknown:
        raise CorpusError(f"manifest {path!r}: unknown column(s) {unknown}; allowed: {list(MANIFEST_COLUMNS)}")
    if "uri" not in columns:
        raise CorpusError(f"manifest {path!r} has no 'uri' column")
    base = os.path.dirname(os.path.abspath(path))
    items = []
    for row_number, row in enumerate(table.to_pylist(), start=1):
        where = f"manifest {path!r}, row {row_number}"
        row = {k: _clean(v) for k, v in row.items()}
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
        items.append(
            VideoItem(video_id=video_id, uri=uri, prompt=prompt, fps=_positive(row.get("fps"), "fps", where), **fields)
        )
    return items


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


def _check_unique(items: list[VideoItem], spec: str) -> None:
    seen: dict[str, str] = {}
    for item in items:
        if item.video_id in seen:
            raise CorpusError(
                f"corpus {spec!r}: duplicate video_id {item.video_id!r} (from {seen[item.video_id]!r} and "
                f"{item.uri!r}); give each video a unique video_id in a manifest"
            )
        seen[item.video_id] = item.uri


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


def in_shard(video_id: str, shard: tuple[int, int]) -> bool:
    """Whether ``video_id`` belongs to shard ``(I, N)``: by a hash of the id, so every driver that runs one
    shard of the same corpus agrees without talking to the others, whatever the manifest's order."""
    digest = hashlib.sha256(video_id.encode()).digest()
    return int.from_bytes(digest[:8], "big") % shard[1] == shard[0]
