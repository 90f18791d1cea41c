"""Stages whose work is done by an estimator backend chosen by name in the config.

``params.backend`` is the backend's own parameter model, parsed by the stage's registry from the
config's ``backend:`` mapping (its ``name`` selects the backend; see ``workers.backends``). The
backend itself is built in ``setup`` (once per worker), so configs, status and cached runs never
import a model library. The backend's identity (its weights) and side inputs (ground truth) go into
the stage's cache key.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pipeline.stage import Stage
from workers.backends import BackendParams, BackendRegistry


class BackendStage(Stage):
    registry: ClassVar[BackendRegistry]
    backend: Any

    @property
    def backend_params(self) -> BackendParams:
        params: BackendParams = getattr(self.params, "backend")
        return params

    def identity(self) -> dict[str, Any]:
        return self.backend_params.identity()

    def side_inputs(self) -> tuple[str, ...]:
        return self.backend_params.side_inputs

    def setup(self) -> None:
        self.backend = self.registry.build(self.backend_params)
