"""Stages whose work is done by an estimator backend chosen by name in the config.

``params.backend`` is the backend's own parameter model, whose ``name`` field selects it; the
backend class named in ``backends`` is imported only in ``setup`` (once per worker), so configs,
status and cached runs never import a model library.
"""

from __future__ import annotations

import importlib
from typing import Any, ClassVar

from pipeline.stage import Stage


class BackendStage(Stage):
    backends: ClassVar[dict[str, str]] = {}
    """backend name -> "module:Class"; the class takes the backend params and has ``run(...)``."""

    backend: Any

    def setup(self) -> None:
        name = self.params.backend.name
        module, _, attribute = self.backends[name].partition(":")
        self.backend = getattr(importlib.import_module(module), attribute)(self.params.backend)
