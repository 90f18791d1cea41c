"""Every config key with its type, default and description, from the pydantic models themselves.

``compose config explain [NAME]`` prints this, so the CLI and the models are one source: the run's
own keys (``run``) and each stage's parameters, nested sections as dotted keys, and a backend
section once per backend (``backend[classical].iterations``).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from types import UnionType
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

RUN = "run"


@dataclass(frozen=True)
class Parameter:
    key: str
    type: str
    default: str
    description: str


def type_name(annotation: Any) -> str:
    """A config author's name for a type: ``int``, ``float | None``, ``'cpu' | 'cuda'``, ``list[float]``."""
    origin = get_origin(annotation)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(annotation))
    if origin in (Union, UnionType):
        return " | ".join(type_name(a) for a in get_args(annotation))
    if annotation is type(None):
        return "None"
    if origin is not None:
        arguments = ", ".join("..." if a is Ellipsis else type_name(a) for a in get_args(annotation))
        return f"{getattr(origin, '__name__', str(origin))}[{arguments}]"
    return getattr(annotation, "__name__", str(annotation).replace("typing.", ""))


def _default(field: Any) -> str:
    if field.is_required():
        return "(required)"
    value = field.get_default(call_default_factory=True)
    if value is PydanticUndefined:
        return "(required)"
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="json")
    return json.dumps(value, default=str)


def parameters(model: type[BaseModel], prefix: str = "") -> Iterator[Parameter]:
    """The leaf parameters of ``model``, nested models flattened to dotted keys (an optional model or a mapping
    of models, such as ``executor.stages``, is one parameter)."""
    backends = getattr(model, "registry", None)
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        if name == "backend" and backends is not None:
            for backend in backends.names():
                params = backends.params_class(backend)
                default = " (default)" if backend == backends.default else ""
                yield Parameter(f"{key}[{backend}]", "section", "", f"the {backend!r} backend{default}")
                for parameter in parameters(params, f"{key}[{backend}]."):
                    if parameter.key != f"{key}[{backend}].name":
                        yield parameter
            continue
        nested = field.annotation
        if isinstance(nested, type) and issubclass(nested, BaseModel):
            yield from parameters(nested, f"{key}.")
            continue
        yield Parameter(key, type_name(field.annotation), _default(field), field.description or "")


def explain(name: str | None = None) -> Iterator[tuple[str, list[Parameter]]]:
    """(section, its parameters) for the run config and every installed stage, or for ``name`` alone."""
    from pipeline import registry
    from pipeline.config import RunConfig, StageOptions

    if name in (None, RUN):
        run = [p for p in parameters(RunConfig) if p.key not in ("executor.stages", "stages")]
        run += list(parameters(StageOptions, "executor.stages.<stage>."))
        run.append(Parameter("stages", "mapping", "(required)", RunConfig.model_fields["stages"].description or ""))
        yield RUN, run
    stages = registry.available() if name is None else [] if name == RUN else [name]
    for stage in stages:
        yield stage, list(parameters(registry.get(stage).Params))


def render(sections: Iterator[tuple[str, list[Parameter]]]) -> str:
    lines: list[str] = []
    for section, params in sections:
        title = "run config (top-level keys)" if section == RUN else f"stages.{section}"
        lines.append(title if params else f"{title}: no parameters")
        for p in params:
            default = f" = {p.default}" if p.default else ""
            lines.append(f"  {p.key}: {p.type}{default}")
            if p.description:
                lines.append(f"      {p.description}")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"
