"""Artifacts: what a stage writes and what other stages read, declared once by the producing stage.

An ``Artifact`` names its producer, its file name inside the producer's slot directory and what it
holds: an Arrow schema (a Parquet table, checked when written), a pydantic model (a JSON side file,
validated when written and parsed when read), or nothing (raw bytes; a name ending in ``/`` is a
folder whose files the stage names freely). Stages list the artifacts they read in ``inputs`` and
those they write in ``outputs``; the graph checks every input against its producer's outputs before
anything runs, and ``ArtifactDir`` refuses to write or read anything undeclared.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TypeVar

import pyarrow as pa
import pyarrow.fs as pafs
from pydantic import BaseModel

from pipeline import layout
from pipeline.store import Store, TableWriter

Model = TypeVar("Model", bound=BaseModel)


@dataclass(frozen=True, eq=False)
class Artifact:
    """One declared output of a stage: ``stage`` writes ``name`` holding ``schema``."""

    stage: str
    name: str
    schema: pa.Schema | type[BaseModel] | None = None

    @property
    def is_folder(self) -> bool:
        return self.name.endswith("/")

    @property
    def is_table(self) -> bool:
        return isinstance(self.schema, pa.Schema)

    @property
    def is_json(self) -> bool:
        return isinstance(self.schema, type) and issubclass(self.schema, BaseModel)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Artifact) and (self.stage, self.name) == (other.stage, other.name)

    def __hash__(self) -> int:
        return hash((self.stage, self.name))

    def __str__(self) -> str:
        return f"{self.stage}/{self.name}"


class CheckedTableWriter:
    """A ``TableWriter`` for one declared table artifact: each part is checked against its schema."""

    def __init__(self, writer: TableWriter, stage: str, artifact: Artifact):
        self.writer, self.stage, self.artifact = writer, stage, artifact

    @property
    def rows(self) -> int:
        return self.writer.rows

    def write(self, table: pa.Table) -> None:
        if not table.schema.equals(self.writer.schema, check_metadata=False):
            raise TypeError(
                f"stage {self.stage!r} wrote a part of {self.artifact} with schema\n{table.schema}\n"
                f"but declares\n{self.writer.schema}"
            )
        self.writer.write(table)

    def __enter__(self) -> CheckedTableWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.__exit__(*exc)  # type: ignore[arg-type]


class ArtifactDir:
    """The directory of one (stage, video, key) slot: what a stage writes to and later stages read from."""

    def __init__(self, store: Store, path: str, stage: str, outputs: tuple[Artifact, ...]):
        self.store = store
        self.path = path
        self.stage = stage
        self.outputs = outputs

    def file(self, artifact: Artifact, member: str = "") -> str:
        """The full store path of ``artifact`` (of ``member`` inside a folder artifact)."""
        if artifact not in self.outputs:
            raise KeyError(
                f"stage {self.stage!r} declares no artifact {artifact}; it declares {[str(a) for a in self.outputs]}"
            )
        if member and not artifact.is_folder:
            raise KeyError(f"{artifact} is a file, not a folder: it has no member {member!r}")
        return layout.join(self.path, artifact.name, member)

    def write_table(self, artifact: Artifact, table: pa.Table) -> None:
        path = self.file(artifact)
        if not isinstance(artifact.schema, pa.Schema):
            raise TypeError(f"{artifact} is not a table artifact")
        if not table.schema.equals(artifact.schema, check_metadata=False):
            raise TypeError(
                f"stage {self.stage!r} wrote {artifact} with schema\n{table.schema}\nbut declares\n{artifact.schema}"
            )
        self.store.write_table(path, table)

    def write_tables(self, artifact: Artifact, tables: Iterable[pa.Table], group_rows: int = 65536) -> int:
        """Write a table artifact from a stream of parts (a corpus-level table, one part per video) in
        bounded memory: parts are checked against the declared schema as they come and written in row
        groups of about ``group_rows`` rows. Returns the rows written."""
        with self.table_writer(artifact, group_rows) as writer:
            for table in tables:
                writer.write(table)
        return writer.rows

    def table_writer(self, artifact: Artifact, group_rows: int = 65536) -> CheckedTableWriter:
        """``write_tables`` for a loop that makes the parts while it does other work: ``with`` it, ``write``
        each part (checked against the declared schema)."""
        schema = artifact.schema
        if not isinstance(schema, pa.Schema):
            raise TypeError(f"{artifact} is not a table artifact")
        writer = self.store.table_writer(self.file(artifact), schema, group_rows)
        return CheckedTableWriter(writer, self.stage, artifact)

    def read_table(self, artifact: Artifact, columns: list[str] | None = None) -> pa.Table:
        return self.store.read_table(self.file(artifact), columns=columns)

    def write_json(self, artifact: Artifact, value: BaseModel) -> None:
        path = self.file(artifact)
        if not artifact.is_json or not isinstance(value, artifact.schema):  # type: ignore[arg-type]
            raise TypeError(
                f"stage {self.stage!r} wrote {artifact} as {type(value).__name__}, but it declares {artifact.schema}"
            )
        self.store.write_json_atomic(path, value.model_dump(mode="json"))

    def read_json(self, artifact: Artifact, model: type[Model]) -> Model:
        """The JSON side file parsed into ``model`` (the artifact's declared model)."""
        if artifact.schema is not model:
            raise TypeError(f"{artifact} holds {artifact.schema}, not {model.__name__}")
        return model.model_validate(json.loads(self.store.read_bytes(self.file(artifact))))

    def write_bytes(self, artifact: Artifact, data: bytes, member: str = "") -> None:
        path = self.file(artifact, member)
        if "/" in layout.join(artifact.name, member).strip("/"):
            self.store.ensure_dir(path.rsplit("/", 1)[0])
        self.store.write_bytes_atomic(path, data)

    def read_bytes(self, artifact: Artifact, member: str = "") -> bytes:
        return self.store.read_bytes(self.file(artifact, member))

    def download(self, artifact: Artifact, local_dir: str) -> None:
        """Copy a folder artifact's files into ``local_dir`` on this machine (from any store)."""
        pafs.copy_files(
            self.file(artifact),
            local_dir,
            source_filesystem=self.store.fs,
            destination_filesystem=pafs.LocalFileSystem(),
        )

    def sizes(self) -> dict[str, int]:
        """Size in bytes of every declared artifact that exists (a folder: the sum of its files)."""
        out: dict[str, int] = {}
        for artifact in self.outputs:
            path = layout.join(self.path, artifact.name)
            info = self.store.fs.get_file_info(path)
            if info.type == pafs.FileType.File:
                out[artifact.name] = info.size
            elif artifact.is_folder and info.type == pafs.FileType.Directory:
                found = self.store.fs.get_file_info(pafs.FileSelector(path, recursive=True))
                out[artifact.name] = sum(f.size for f in found if f.type == pafs.FileType.File)
        return out


def check_declared(stage: str, outputs: tuple[Artifact, ...]) -> None:
    """A stage's outputs name that stage and are unique; raises ValueError otherwise."""
    names = [a.name for a in outputs]
    if len(set(names)) != len(names):
        raise ValueError(f"stage {stage!r} declares an artifact twice: {names}")
    strangers = [str(a) for a in outputs if a.stage != stage]
    if strangers:
        raise ValueError(f"stage {stage!r} declares outputs of another stage: {strangers}")
