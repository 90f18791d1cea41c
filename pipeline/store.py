"""The artifact store: one root on any ``pyarrow.fs`` filesystem (local directory, ``s3://``, ...).

Outputs are written in place under ``<root>/<stage>/<video_id>/<key>/`` and a completion record is
written last. On a local filesystem the record goes through a temporary name and an atomic rename;
on object stores a single-object PUT is already atomic (no directories are created there: keys
need no parents). A directory without its record is never
read as finished, so a crash or a kill mid-write is indistinguishable from "not started".
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import uuid
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from pipeline.s3_listing import PagedLister, paged_lister


def _is_uri(text: str) -> bool:
    return "://" in text


SECRET_QUERY_KEYS = ("access_key", "secret_key", "session_token", "password", "token", "key", "secret")


def redact_uri(uri: str) -> str:
    """``uri`` without its credentials (a user:password part, secret query parameters), for records and messages."""
    import re
    from urllib.parse import urlsplit, urlunsplit

    if not _is_uri(uri):
        return uri
    parts = urlsplit(uri)
    netloc = ("***@" if "@" in parts.netloc else "") + parts.netloc.rsplit("@", 1)[-1]
    secrets = "|".join(SECRET_QUERY_KEYS)
    query = re.sub(rf"(?i)(^|&)({secrets})=[^&]*", r"\1\2=***", parts.query)
    return urlunsplit((parts.scheme, netloc, parts.path, query, parts.fragment))


def _filesystem_uri(uri: str) -> str:
    """``uri`` as handed to pyarrow: an ``s3://`` store opens its files lazily unless the URI says otherwise,
    so a small file is one PUT rather than a multipart upload's three requests (a write's errors still
    surface when it is closed, inside the same store operation)."""
    if uri.startswith("s3://") and "allow_delayed_open=" not in uri:
        return uri + ("&" if "?" in uri else "?") + "allow_delayed_open=true"
    return uri


S3_TIMEOUTS = ("connect_timeout", "request_timeout")
"""Query parameters of an ``s3://`` store that pyarrow's URI parser does not take: seconds the S3 client waits
to connect and for a request (its default request timeout is 3 s, too short for a large listing page on a
slow S3-compatible server)."""


def _open_filesystem(uri: str) -> tuple[pafs.FileSystem, str]:
    """``pyarrow.fs.FileSystem.from_uri``, with ``S3_TIMEOUTS`` taken from an ``s3://`` URI's query."""
    from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

    parts = urlsplit(uri)
    query = parse_qsl(parts.query, keep_blank_values=True)
    timeouts = {key: value for key, value in query if key in S3_TIMEOUTS}
    if parts.scheme != "s3" or not timeouts:
        fs, path = pafs.FileSystem.from_uri(uri)
        return fs, str(path)
    try:
        seconds = {key: float(value) for key, value in timeouts.items()}
    except ValueError:
        raise ValueError(f"{' and '.join(timeouts)} must be seconds, got {timeouts}") from None
    rest = urlencode([(key, value) for key, value in query if key not in S3_TIMEOUTS])
    fs, root = pafs.FileSystem.from_uri(urlunsplit(parts._replace(query=rest)))
    options = fs.__reduce__()[1][0]  # the options the URI gave, as S3FileSystem's keyword arguments
    return pafs.S3FileSystem(**{**options, **seconds}), root


def _walk_local(folder: str, recursive: bool) -> Iterator[str]:
    """The files under the local directory ``folder`` relative to it, one directory entry at a time."""
    with os.scandir(folder) as entries:
        for entry in entries:
            if entry.is_file():
                yield entry.name
            elif recursive and entry.is_dir():
                try:
                    for name in _walk_local(entry.path, recursive):
                        yield f"{entry.name}/{name}"
                except FileNotFoundError:  # removed while it was walked: nothing of it is left to list
                    continue


class StoreError(OSError):
    """The store cannot be read or written (unreachable, read-only, no permission): not a per-video failure."""


Method = TypeVar("Method", bound=Callable[..., Any])


def _unusable_store(action: str, uri: str, exc: OSError) -> StoreError:
    """The ``StoreError`` for an I/O failure while doing ``action`` (read, write) to the store at ``uri``."""
    return StoreError(
        f"cannot {action} the store {redact_uri(uri)} ({exc}); check its URI, credentials, network, free space "
        "and permissions"
    )


def _store_io(action: str) -> Callable[[Method], Method]:
    """Turn an I/O failure of a ``Store`` method into a ``StoreError`` that says what could not be done to which
    store; a missing file stays ``FileNotFoundError`` (an absent record is no failure)."""

    def wrap(method: Method) -> Method:
        @functools.wraps(method)
        def guarded(self: Any, *args: Any, **kwargs: Any) -> Any:
            try:
                return method(self, *args, **kwargs)
            except (FileNotFoundError, StoreError):
                raise
            except OSError as exc:
                raise _unusable_store(action, self.uri, exc) from exc

        return guarded  # type: ignore[return-value]

    return wrap


COMPACT_PARTS = 1024
"""A ``TableWriter`` merges its pending parts into one table every this many parts."""


class TableWriter:
    """One Parquet file written from parts handed to ``write`` one at a time (each of ``schema``), in row
    groups of about ``group_rows`` rows, holding no more than one row group in memory. A context manager:
    the file is complete when the ``with`` block ends (``rows`` then counts what was written)."""

    def __init__(self, store: Store, path: str, schema: pa.Schema, group_rows: int):
        self.uri, self.path, self.schema, self.group_rows = store.uri, path, schema, group_rows
        self.rows = 0
        self._pending: list[pa.Table] = []
        self._pending_rows = 0
        self._writer = self._open(store.fs)

    @_store_io("write")
    def _open(self, fs: pafs.FileSystem) -> pq.ParquetWriter:
        return pq.ParquetWriter(self.path, self.schema, filesystem=fs, compression="zstd")

    @_store_io("write")
    def write(self, table: pa.Table) -> None:
        self._pending.append(table)
        self._pending_rows += table.num_rows
        if len(self._pending) >= COMPACT_PARTS:  # a small table costs kilobytes of its own: merge them as they come
            self._pending = [pa.concat_tables(self._pending).combine_chunks()]
        if self._pending_rows >= self.group_rows:
            self._writer.write_table(pa.concat_tables(self._pending), row_group_size=self.group_rows)
            self.rows += self._pending_rows
            self._pending, self._pending_rows = [], 0

    @_store_io("write")
    def close(self) -> None:
        if self._pending or not self.rows:
            self._writer.write_table(pa.concat_tables(self._pending) if self._pending else self.schema.empty_table())
            self.rows += self._pending_rows
            self._pending, self._pending_rows = [], 0
        self._writer.close()

    def __enter__(self) -> TableWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        if kind is None:
            self.close()
        else:  # the part written so far is left without a record, which no reader takes for finished
            with contextlib.suppress(Exception):
                self._writer.close()


class Store:
    """A root directory on a pyarrow filesystem, with the few operations the engine needs."""

    def __init__(self, uri: str):
        if not _is_uri(uri):
            uri = os.path.abspath(uri)
        self.uri = uri
        try:
            self.fs, self.root = _open_filesystem(_filesystem_uri(uri))
        except (OSError, ValueError) as exc:
            raise StoreError(
                f"cannot open the store {redact_uri(uri)} ({exc}); check its URI, credentials and network"
            ) from exc
        self._local = isinstance(self.fs, pafs.LocalFileSystem)

    def __reduce__(self) -> tuple[type[Store], tuple[str]]:
        return (Store, (self.uri,))

    @_store_io("read")
    def exists(self, path: str) -> bool:
        return bool(self.fs.get_file_info(path).type != pafs.FileType.NotFound)

    @_store_io("write")
    def ensure_dir(self, path: str) -> None:
        """Create the directory ``path`` and its parents. Object stores have no directories (a key needs no
        parent), so there this writes nothing: creating them would cost a request per level."""
        if self._local:
            self.fs.create_dir(path, recursive=True)

    @_store_io("write")
    def reset_dir(self, path: str) -> None:
        """Make ``path`` an empty directory, deleting whatever a previous attempt left there."""
        if self.exists(path):
            self.fs.delete_dir(path)
        self.ensure_dir(path)

    @_store_io("write")
    def delete_file(self, path: str) -> None:
        """Delete ``path`` if it exists (asking first would be one more request on object stores)."""
        with contextlib.suppress(FileNotFoundError):
            self.fs.delete_file(path)

    @_store_io("read")
    def list_files(self, path: str, recursive: bool = False) -> list[str]:
        """Paths of the files under the directory ``path`` (relative to it, ``/``-separated); [] when it does not
        exist. One listing request per 1,000 entries on object stores."""
        selector = pafs.FileSelector(path, recursive=recursive, allow_not_found=True)
        prefix = path.rstrip("/") + "/"
        return [
            info.path[len(prefix) :]
            for info in self.fs.get_file_info(selector)
            if info.type == pafs.FileType.File and info.path.startswith(prefix)
        ]

    def iter_files(self, path: str, recursive: bool = False) -> Iterator[str]:
        """The paths of the files under the directory ``path`` (relative to it, ``/``-separated), as a stream:
        a directory scan on local disks (nothing held but the entry being read), S3's listing a page of 1,000
        at a time on ``s3://`` stores (``pipeline.s3_listing``), else ``list_files`` (pyarrow's listing, whole)."""
        if self._local:
            entries = _walk_local(path, recursive)
        elif (lister := self._paged_lister) is not None:
            entries = lister(path, recursive)
        else:
            entries = iter(self.list_files(path, recursive))
        try:
            yield from entries
        except FileNotFoundError:
            return
        except OSError as exc:  # raised while the stream is read, where ``_store_io`` cannot see it
            raise _unusable_store("read", self.uri, exc) from exc

    @functools.cached_property
    def _paged_lister(self) -> PagedLister | None:
        return paged_lister(self.fs)

    @_store_io("read")
    def read_bytes(self, path: str) -> bytes:
        with self.fs.open_input_stream(path) as f:
            return bytes(f.read())

    @_store_io("write")
    def write_bytes_atomic(self, path: str, data: bytes) -> None:
        """Write ``data`` so that readers see either nothing or all of it."""
        if not self._local:
            with self.fs.open_output_stream(path) as f:
                f.write(data)
            return
        tmp = f"{path}.tmp-{uuid.uuid4().hex}"
        with self.fs.open_output_stream(tmp) as f:
            f.write(data)
        self.fs.move(tmp, path)

    @_store_io("write")
    def create_exclusive(self, path: str, data: bytes) -> bool:
        """Create the file ``path`` holding ``data`` unless it exists; whether this call created it. Atomic on
        local (and NFS) file systems; on object stores a create-if-absent checked by reading back (see
        ``pipeline.lease``)."""
        if self._local:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                return False
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            return True
        if self.exists(path):
            return False
        with self.fs.open_output_stream(path) as f:
            f.write(data)
        return self.read_bytes(path) == data

    def read_json(self, path: str) -> dict[str, Any] | None:
        """The JSON object at ``path``, or None when there is none (or it is not a JSON object). A store that
        cannot be read at all raises ``StoreError``: an unreachable store is not a store without records."""
        try:
            value = json.loads(self.read_bytes(path))
        except FileNotFoundError:
            return None
        except json.JSONDecodeError:
            return None
        return value if isinstance(value, dict) else None

    def write_json_atomic(self, path: str, obj: Any) -> None:
        self.write_bytes_atomic(path, json.dumps(obj, indent=2, sort_keys=True).encode() + b"\n")

    @_store_io("write")
    def write_table(self, path: str, table: pa.Table) -> None:
        pq.write_table(table, path, filesystem=self.fs, compression="zstd")

    def table_writer(self, path: str, schema: pa.Schema, group_rows: int) -> TableWriter:
        """A Parquet file written part by part (``TableWriter``): for tables whose parts come from a loop
        that also does other work (an export that writes its dataset and its per-video ledger together)."""
        return TableWriter(self, path, schema, group_rows)

    def write_tables(self, path: str, schema: pa.Schema, tables: Iterable[pa.Table], group_rows: int) -> int:
        """Write ``tables`` (each of ``schema``) one after another as one Parquet file (``TableWriter``);
        returns the rows written."""
        with self.table_writer(path, schema, group_rows) as writer:
            for table in tables:
                writer.write(table)
        return writer.rows

    @_store_io("read")
    def read_table(self, path: str, columns: list[str] | None = None) -> pa.Table:
        return pq.read_table(path, columns=columns, filesystem=self.fs)
