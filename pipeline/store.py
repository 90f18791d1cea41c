"""The artifact store: one root on any ``pyarrow.fs`` filesystem (local directory, ``s3://``, ...).

Outputs are written in place under ``<root>/<stage>/<video_id>/<key>/`` and a completion record is
written last. On a local filesystem the record goes through a temporary name and an atomic rename;
on object stores a single-object PUT is already atomic. A directory without its record is never
read as finished, so a crash or a kill mid-write is indistinguishable from "not started".
"""

from __future__ import annotations

import json
import os
import uuid
from typing import Any

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from pipeline import layout


def _is_uri(text: str) -> bool:
    return "://" in text


class Store:
    """A root directory on a pyarrow filesystem, with the few operations the engine needs."""

    def __init__(self, uri: str):
        if not _is_uri(uri):
            uri = os.path.abspath(uri)
        self.uri = uri
        self.fs, self.root = pafs.FileSystem.from_uri(uri)
        self._local = isinstance(self.fs, pafs.LocalFileSystem)

    def __reduce__(self):
        return (Store, (self.uri,))

    def exists(self, path: str) -> bool:
        return self.fs.get_file_info(path).type != pafs.FileType.NotFound

    def ensure_dir(self, path: str) -> None:
        self.fs.create_dir(path, recursive=True)

    def reset_dir(self, path: str) -> None:
        """Make ``path`` an empty directory, deleting whatever a previous attempt left there."""
        if self.exists(path):
            self.fs.delete_dir(path)
        self.fs.create_dir(path, recursive=True)

    def delete_file(self, path: str) -> None:
        if self.exists(path):
            self.fs.delete_file(path)

    def read_bytes(self, path: str) -> bytes:
        with self.fs.open_input_stream(path) as f:
            return f.read()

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

    def read_json(self, path: str) -> dict[str, Any] | None:
        """The JSON object at ``path``, or None when there is none (or it is unreadable)."""
        try:
            return json.loads(self.read_bytes(path))
        except (FileNotFoundError, OSError, json.JSONDecodeError):
            return None

    def write_json_atomic(self, path: str, obj: Any) -> None:
        self.write_bytes_atomic(path, json.dumps(obj, indent=2, sort_keys=True).encode() + b"\n")

    def write_table(self, path: str, table: pa.Table) -> None:
        pq.write_table(table, path, filesystem=self.fs, compression="zstd")

    def read_table(self, path: str, columns: list[str] | None = None) -> pa.Table:
        return pq.read_table(path, columns=columns, filesystem=self.fs)


class ArtifactDir:
    """The artifact directory of one (stage, video, key): what a stage reads from or writes to.

    ``schemas`` maps each declared artifact name to its Arrow schema (None for non-table files);
    writing an undeclared artifact, or a table whose schema differs from the declared one, is an
    error, so a stage's outputs are always what it says they are.
    """

    def __init__(self, store: Store, path: str, stage: str, schemas: dict[str, pa.Schema | None]):
        self.store = store
        self.path = path
        self.stage = stage
        self.schemas = schemas

    def file(self, name: str) -> str:
        """The full store path of artifact ``name`` (for writers that take a path and filesystem)."""
        self._check_declared(name)
        return layout.join(self.path, name)

    def _check_declared(self, name: str) -> None:
        """Declared names are files, or folders (ending in ``/``) whose files the stage names freely."""
        if name not in self.schemas and not any(k.endswith("/") and name.startswith(k) and len(name) > len(k) for k in self.schemas):
            raise KeyError(
                f"stage {self.stage!r} has no artifact named {name!r}; declared: {sorted(self.schemas)}"
            )

    def write_table(self, name: str, table: pa.Table) -> None:
        self._check_declared(name)
        expected = self.schemas[name]
        if expected is not None and not table.schema.equals(expected, check_metadata=False):
            raise TypeError(
                f"stage {self.stage!r} wrote artifact {name!r} with schema\n{table.schema}\n"
                f"but declares\n{expected}"
            )
        if "/" in name:
            self.store.ensure_dir(self.file(name).rsplit("/", 1)[0])
        self.store.write_table(self.file(name), table)

    def read_table(self, name: str, columns: list[str] | None = None) -> pa.Table:
        return self.store.read_table(self.file(name), columns=columns)

    def write_json(self, name: str, obj: Any) -> None:
        self.store.write_json_atomic(self.file(name), obj)

    def read_json(self, name: str) -> dict[str, Any] | None:
        return self.store.read_json(self.file(name))

    def write_bytes(self, name: str, data: bytes) -> None:
        path = self.file(name)
        if "/" in name:
            self.store.ensure_dir(path.rsplit("/", 1)[0])
        self.store.write_bytes_atomic(path, data)

    def read_bytes(self, name: str) -> bytes:
        return self.store.read_bytes(self.file(name))

    def sizes(self) -> dict[str, int]:
        """Size in bytes of every declared artifact that exists."""
        out = {}
        for name in sorted(self.schemas):
            path = layout.join(self.path, name)
            info = self.store.fs.get_file_info(path)
            if info.type == pafs.FileType.File:
                out[name] = info.size
            elif name.endswith("/") and info.type == pafs.FileType.Directory:
                found = self.store.fs.get_file_info(pafs.FileSelector(path, recursive=True))
                out[name] = sum(f.size for f in found if f.type == pafs.FileType.File)
        return out

