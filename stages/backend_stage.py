"""Stages whose work is done by an estimator backend chosen by name in the config.

``params.backend`` is the backend's own parameter model, parsed by the stage's registry from the
config's ``backend:`` mapping (its ``name`` selects the backend; see ``workers.backends``). The
backend itself is built in ``setup`` (once per worker), so configs, status and cached runs never
import a model library. The backend's identity (its weights) and side inputs (ground truth) go into
the stage's cache key.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import SerializeAsAny, field_validator

from pipeline.stage import Stage, StageParams
from workers.backends import BackendParams, BackendRegistry


class BackendStageParams(StageParams):
    """Params of a backend stage: ``backend`` is parsed by the stage's ``registry`` (by its ``name``).

    Subclasses set ``registry`` and give ``backend`` its default (``registry.default_params``)."""

    registry: ClassVar[BackendRegistry]
    backend: SerializeAsAny[BackendParams]

    @field_validator("backend", mode="before")
    @classmethod
    def _parse_backend(cls, value: Any) -> BackendParams:
        return cls.registry.parse(value)


class BackendStage(Stage):
    registry: ClassVar[BackendRegistry]
    params: BackendStageParams
    backend: Any

    def identity(self) -> dict[str, Any]:
        return self.params.backend.identity()

    def side_inputs(self) -> tuple[str, ...]:
        return self.params.backend.side_inputs

    def setup(self) -> None:
        self.backend = self.registry.build(self.params.backend)
