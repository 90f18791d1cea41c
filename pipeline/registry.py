"""Stage discovery by name: installed ``compose.stages`` entry points, plus stages registered in code.

Entry points are loaded lazily, so ``compose --help`` imports no stage (and no model library).
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pipeline.stage import Stage

ENTRY_POINT_GROUP = "compose.stages"
_registered: dict[str, type[Stage]] = {}


def register_stage(cls: type[Stage]) -> type[Stage]:
    """Make a stage class available by its ``name`` (usable as a class decorator in plugins)."""
    _registered[cls.name] = cls
    return cls


def available() -> list[str]:
    return sorted({*_registered, *(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP))})


def get(name: str) -> type[Stage]:
    if name in _registered:
        return _registered[name]
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            cls = ep.load()
            if cls.name != name:
                raise KeyError(f"entry point {name!r} loads a stage named {cls.name!r}")
            _registered[name] = cls
            return cls
    raise KeyError(f"no stage named {name!r}; available: {available()}")
