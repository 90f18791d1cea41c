"""Estimator backends of the model stages, chosen by ``name`` in the config: one registry per stage.

A backend is one module holding ``Params`` (a ``BackendParams`` subclass whose ``name`` field is a
``Literal`` of the name or names it answers to) and ``Backend`` (built from its params once per worker,
with the heavy imports inside). A stage's registry maps each name to its module; modules are imported
only when a config names them, and only their params at that (cheap), so configs, status and cached
runs never import a model library. Adding a backend is one new module and one line in the stage's
registry (``workers/backends/<stage>/__init__.py``), or, from a plugin (``plugins:`` in the run
config), one call to ``register``.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any, ClassVar

from pipeline.stage import Resources, StageParams


class BackendParams(StageParams):
    """Base of every backend's parameters. ``name`` selects the backend."""

    name: str
    side_inputs: ClassVar[tuple[str, ...]] = ()
    """Manifest file columns the backend reads (``gt_uri`` for ground truth); they enter the stage's cache key."""

    def resources(self) -> Resources | None:
        """What a worker of this backend needs, or None for the stage's default."""
        return None

    def identity(self) -> dict[str, Any]:
        """Facts about the model that change the output without changing the params (weights, versions),
        for the cache key. Cheap: file sizes and times, package versions; never a download."""
        return {}


class BackendRegistry:
    """The backends of one stage: name -> module path, the default name, and how to parse and build."""

    def __init__(self, stage: str, default: str, modules: dict[str, str]):
        self.stage = stage
        self.default = default
        self.modules = dict(modules)

    def register(self, name: str, module: str) -> None:
        """Make ``module`` (holding ``Params`` and ``Backend``) the backend called ``name``."""
        self.modules[name] = module

    def names(self) -> list[str]:
        return sorted(self.modules)

    def module(self, name: str) -> ModuleType:
        if name not in self.modules:
            raise ValueError(self.unknown(name))
        return importlib.import_module(self.modules[name])

    def unknown(self, name: object) -> str:
        import difflib

        close = difflib.get_close_matches(str(name), self.names(), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return f"unknown {self.stage} backend {name!r}{hint} (available: {', '.join(self.names())})"

    def params_class(self, name: str) -> type[BackendParams]:
        params: type[BackendParams] = self.module(name).Params
        return params

    def default_params(self) -> BackendParams:
        return self.params_class(self.default)()

    def parse(self, value: Any) -> BackendParams:
        """A config's ``backend:`` section (a mapping with ``name``, default the registry's default) as its params."""
        if isinstance(value, BackendParams):
            return value
        if not isinstance(value, dict):
            raise ValueError(
                f"backend must be a mapping with a 'name' (one of {', '.join(self.names())}), got {value!r}"
            )
        name = value.get("name", self.default)
        if name not in self.modules:
            raise ValueError(self.unknown(name))
        return self.params_class(name).model_validate({**value, "name": name})

    def build(self, params: BackendParams) -> Any:
        """The backend for ``params``: its model loads here, once per worker."""
        return self.module(params.name).Backend(params)
