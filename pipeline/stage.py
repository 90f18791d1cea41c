"""The stage contract.

A stage turns the input artifacts of one video (or, for a corpus-level stage, of every finished
video) into output artifacts. Its lifecycle is: cheap constructor, ``setup()`` once per worker
(load models here), ``process(ctx)`` per video, ``teardown()``. The engine owns scheduling,
caching and errors; a stage never calls Ray and never looks at the cache.

A stage declares, as class attributes the engine checks before anything runs:
``name``, ``version`` (bump it when the code's output changes: it is part of the cache key),
``scope`` ("video" or "corpus"), ``inputs`` (names of upstream stages), ``outputs`` (artifact file
name -> Arrow schema, or None for non-table files), ``Params`` (a pydantic model of its config
section) and ``resources``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import pyarrow as pa
from pydantic import BaseModel, ConfigDict

from pipeline.corpus import VideoItem
from pipeline.store import ArtifactDir

Scope = Literal["video", "corpus"]


class StageParams(BaseModel):
    """Base of every stage's parameter model: frozen, and unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)


@dataclass(frozen=True)
class Resources:
    """What one worker of a stage needs; replicas and batch sizes are run config, not stage data."""

    num_cpus: float = 1.0
    num_gpus: float = 0.0
    memory_bytes: int = 0


class StageError(Exception):
    """An expected, per-video failure with a short machine-readable ``code`` and a message for humans.

    Raise it for bad input ("corrupt", "empty", ...). Any other exception raised by a stage is
    recorded with code "error" and its traceback, and the run goes on with the other videos.
    """

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


@dataclass
class VideoContext:
    """What ``Stage.process`` sees for one video."""

    video: VideoItem
    inputs: dict[str, ArtifactDir]
    output: ArtifactDir
    frames: int = 0
    """Set by the stage to the number of frames it processed (for frames-per-second figures)."""


@dataclass
class CorpusContext:
    """What ``Stage.process_corpus`` sees: the finished inputs of every video that has them."""

    videos: list[VideoItem]
    inputs: dict[str, dict[str, ArtifactDir]]
    """``inputs[stage_name][video_id]`` for each upstream stage and each video finished there."""
    output: ArtifactDir
    frames: int = 0


class Stage:
    """Base class of all stages. Subclasses set the class attributes and override ``process``."""

    name: ClassVar[str]
    version: ClassVar[str] = "1"
    scope: ClassVar[Scope] = "video"
    inputs: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[dict[str, pa.Schema | None]] = {}
    Params: ClassVar[type[StageParams]] = StageParams
    resources: ClassVar[Resources] = Resources()

    def __init__(self, params: StageParams):
        self.params = params

    def identity(self) -> dict[str, Any]:
        """Extra facts that change the output without changing params (model file hashes, ...).

        They go into the cache key. Keep this cheap: it runs for every status and run.
        """
        return {}

    def setup(self) -> None:
        """Load models and other per-worker state. Runs at most once per worker, lazily."""

    def process(self, ctx: VideoContext) -> None:
        raise NotImplementedError(f"stage {self.name!r} does not implement per-video processing")

    def process_corpus(self, ctx: CorpusContext) -> None:
        raise NotImplementedError(f"stage {self.name!r} does not implement corpus-level processing")

    def teardown(self) -> None:
        """Release what ``setup`` acquired."""


@dataclass(frozen=True)
class StageSpec:
    """A stage class with its validated parameters: what the graph and the executors work with."""

    cls: type[Stage]
    params: StageParams

    @property
    def name(self) -> str:
        return self.cls.name

    @property
    def resources(self) -> Resources:
        """What one worker needs: the backend's own declaration where the stage's backend makes one
        (``params.backend.resources()``), else the stage's."""
        declare = getattr(getattr(self.params, "backend", None), "resources", None)
        return declare() if callable(declare) else self.cls.resources

    def build(self) -> Stage:
        return self.cls(self.params)
