"""The stage contract.

A stage turns the input artifacts of one video (or, for a corpus-level stage, of every finished
video) into output artifacts. Its lifecycle is: cheap constructor, ``setup()`` once per worker
(load models here), ``process(ctx)`` per video, ``teardown()``. The engine owns scheduling,
caching and errors; a stage never calls Ray and never looks at the cache.

A stage declares, as class attributes the engine checks before anything runs:
``name``, ``version`` (bump it when the code's output changes: it is part of the cache key),
``scope`` ("video" or "corpus"), ``inputs`` (the upstream ``Artifact`` constants it reads),
``outputs`` (the ``Artifact`` constants it writes), ``Params`` (a pydantic model of its config
section) and ``resources``. Two methods add to the cache key: ``identity()`` (facts such as model
file hashes) and ``side_inputs()`` (manifest file columns it reads besides its artifacts, such as
``gt_uri``). A stage whose result is meant for other tools implements ``publish`` too, through
which ``compose export`` stages, validates and commits it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import UnionType
from typing import Any, ClassVar, Literal, TypeVar, Union, get_args, get_origin

import pyarrow as pa
from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator

from pipeline.artifact import Artifact, ArtifactDir
from pipeline.corpus import VideoItem
from pipeline.summary import StatusReport

Scope = Literal["video", "corpus"]
Model = TypeVar("Model", bound=BaseModel)


class StageParams(BaseModel):
    """Base of every stage's parameter model: frozen, unknown keys are errors, and a number field takes no
    boolean (``max_frames: true`` would otherwise become 1)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _numbers_are_not_booleans(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if isinstance(value, bool) and field is not None and _is_number(field.annotation):
            raise ValueError(f"expected a number, got {value!r}")
        return value


def _is_number(annotation: Any) -> bool:
    """Whether a field's annotation is int or float (or an optional / union of them)."""
    if annotation in (int, float):
        return True
    if get_origin(annotation) not in (Union, UnionType):
        return False
    arguments = [a for a in get_args(annotation) if a is not type(None)]
    return bool(arguments) and all(a in (int, float) for a in arguments)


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


class PublishError(Exception):
    """``Stage.publish`` refuses: nothing is published, and the message says why and what to do."""


@dataclass
class Inputs:
    """The upstream artifacts a reader may read for one video: its declared inputs, in finished slots."""

    slots: dict[str, ArtifactDir]
    """Finished slot of each upstream stage, by stage name."""
    declared: tuple[Artifact, ...]
    reader: str = "this stage"

    def dir(self, artifact: Artifact) -> ArtifactDir:
        """The upstream slot holding ``artifact`` (which must be a declared input)."""
        if artifact not in self.declared:
            raise KeyError(f"{self.reader} reads {artifact}, which is not among its declared inputs")
        if artifact.stage not in self.slots:
            raise KeyError(f"{self.reader} reads {artifact}, but stage {artifact.stage!r} has not finished")
        return self.slots[artifact.stage]

    def read_table(self, artifact: Artifact, columns: list[str] | None = None) -> pa.Table:
        return self.dir(artifact).read_table(artifact, columns)

    def read_json(self, artifact: Artifact, model: type[Model]) -> Model:
        return self.dir(artifact).read_json(artifact, model)

    def read_bytes(self, artifact: Artifact, member: str = "") -> bytes:
        return self.dir(artifact).read_bytes(artifact, member)


@dataclass
class VideoContext:
    """What ``Stage.process`` sees for one video: its declared inputs, and its own output."""

    video: VideoItem
    inputs: Inputs
    output: ArtifactDir
    frames: int = 0
    """Set by the stage to the number of frames it processed (for frames-per-second figures)."""
    verdict: str | None = None
    """Set by a stage whose success can still be a "no" (the robot check's ``not feasible``): the run
    summary counts videos per verdict, cached ones included, and names those of every verdict but the
    most common."""


@dataclass
class CorpusContext:
    """What ``Stage.process_corpus`` sees: the finished inputs of every video that has them."""

    video_ids: list[str]
    """The videos with at least one finished input, sorted: the ids the slots already hold, not the corpus's
    rows (a corpus-level stage over a million videos would hold about 320 bytes more a video)."""
    slots: Mapping[str, Mapping[str, ArtifactDir]]
    """``slots[stage_name][video_id]`` for each upstream stage and each video finished there."""
    output: ArtifactDir
    declared: tuple[Artifact, ...] = ()
    frames: int = 0
    verdict: str | None = None
    """A one-line result for the run summary (e.g. which videos an export holds)."""

    def has(self, video_id: str, artifact: Artifact) -> bool:
        """Whether the stage of ``artifact`` (a declared input) finished for ``video_id``."""
        if artifact not in self.declared:
            raise KeyError(f"stage {self.output.stage!r} reads {artifact}, which is not among its declared inputs")
        return video_id in self.slots.get(artifact.stage, {})

    def missing(self, video_id: str) -> list[str]:
        """The upstream stages that have not finished for ``video_id``."""
        return [
            stage
            for stage in dict.fromkeys(a.stage for a in self.declared)
            if video_id not in self.slots.get(stage, {})
        ]

    def inputs(self, video_id: str) -> Inputs:
        """The declared inputs of one video, from the stages that finished for it."""
        slots = {stage: by_video[video_id] for stage, by_video in self.slots.items() if video_id in by_video}
        return Inputs(slots, self.declared, f"stage {self.output.stage!r} for video {video_id!r}")


@dataclass
class PublishContext:
    """What ``Stage.publish`` sees: the finished outputs of the stage and a local folder to fill.

    ``staging`` is empty and beside the target; whatever ``publish`` writes there replaces the target
    only when it returns. ``videos`` holds a per-video stage's finished slots by video id, ``corpus``
    a corpus-level stage's slot. ``status`` and ``runs`` (every run summary in the store, oldest first)
    are for pages that report on the run itself.
    """

    staging: str
    config_path: str
    store_uri: str
    videos: dict[str, ArtifactDir] = field(default_factory=dict)
    corpus: ArtifactDir | None = None
    status: StatusReport | None = None
    runs: list[dict[str, Any]] = field(default_factory=list)


class Stage:
    """Base class of all stages. Subclasses set the class attributes and override ``process``."""

    name: ClassVar[str]
    version: ClassVar[str] = "1"
    scope: ClassVar[Scope] = "video"
    inputs: ClassVar[tuple[Artifact, ...]] = ()
    outputs: ClassVar[tuple[Artifact, ...]] = ()
    Params: ClassVar[type[StageParams]] = StageParams
    resources: ClassVar[Resources] = Resources()

    def __init__(self, params: StageParams):
        self.params = params

    @classmethod
    def upstream(cls) -> tuple[str, ...]:
        """The stages whose artifacts this stage reads, in first-use order."""
        return tuple(dict.fromkeys(a.stage for a in cls.inputs))

    def identity(self) -> dict[str, Any]:
        """Extra facts that change the output without changing params (model file hashes, ...).

        They go into the cache key. Keep this cheap: it runs for every status and run.
        """
        return {}

    def side_inputs(self) -> tuple[str, ...]:
        """Manifest file columns (``VideoItem`` fields such as ``gt_uri``) the stage reads besides its
        artifacts; the files' fingerprints go into its cache key."""
        return ()

    def setup(self) -> None:
        """Load models and other per-worker state. Runs at most once per worker, lazily."""

    def process(self, ctx: VideoContext) -> None:
        raise NotImplementedError(f"stage {self.name!r} does not implement per-video processing")

    def process_corpus(self, ctx: CorpusContext) -> None:
        raise NotImplementedError(f"stage {self.name!r} does not implement corpus-level processing")

    def publish(self, ctx: PublishContext) -> list[str]:
        """Fill ``ctx.staging`` with this stage's result for other tools and check it; returns lines
        for the user. Raise ``PublishError`` to refuse (nothing is then published)."""
        raise PublishError(f"stage {self.name!r} has nothing to export; see `compose stages` for the stages that do")

    def teardown(self) -> None:
        """Release what ``setup`` acquired."""


def can_publish(cls: type[Stage]) -> bool:
    return cls.publish is not Stage.publish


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
        declared = declare() if callable(declare) else None
        return declared if isinstance(declared, Resources) else self.cls.resources

    def build(self) -> Stage:
        return self.cls(self.params)
