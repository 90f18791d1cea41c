"""Stage discovery by name: stages registered in code, installed ``compose.stages`` entry points,
and, where the project is not installed (a Ray job's uploaded working directory), the module
``stages.<name>`` of the working tree.

Everything is loaded lazily, so ``compose --help`` imports no stage (and no model library).
"""

from __future__ import annotations

import importlib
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
            cls: type[Stage] = ep.load()
            if cls.name != name:
                raise KeyError(f"entry point {name!r} loads a stage named {cls.name!r}")
            _registered[name] = cls
            return cls
    found = _from_working_tree(name)
    if found is not None:
        _registered[name] = found
        return found
    raise KeyError(f"no stage named {name!r}{did_you_mean(name, available())} (available: {', '.join(available())})")


def did_you_mean(name: str, choices: list[str]) -> str:
    """``"; did you mean 'x'?"`` for the choice closest to a misspelt ``name``, or ``""``."""
    import difflib

    close = difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _from_working_tree(name: str) -> type[Stage] | None:
    from pipeline.stage import Stage

    try:
        module = importlib.import_module(f"stages.{name}")
    except ImportError:
        return None
    for value in vars(module).values():
        if isinstance(value, type) and issubclass(value, Stage) and getattr(value, "name", None) == name:
            return value
    return None
