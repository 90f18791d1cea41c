"""Run configuration: a YAML file validated into frozen, typed objects.

Top-level keys::

    store: ../runs/local        # artifact store root: a directory or any pyarrow.fs URI (s3://...)
    corpus: ../data/demo/manifest.csv   # a directory of videos, a glob, or a manifest file
    plugins: []                 # extra modules to import; they may register stages
    executor: {kind: inprocess}
    stages:                     # the stages to run, each with its own parameters
      decode: {max_frames: 300, long_side: 640}

Relative paths in ``store`` and ``corpus`` are relative to the directory of the config file.
An unknown or mistyped key anywhere is an error that names the key and the file; every error of a
file is reported at once, with the nearest valid name for a misspelt key, stage or backend.
``compose config explain`` lists every key with its type, default and description.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from pipeline import registry
from pipeline.stage import StageSpec


class ConfigError(ValueError):
    """The config file is missing, malformed, or holds an invalid value."""


class StageOptions(BaseModel):
    """How one stage is scheduled on Ray: run config, not stage data."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    concurrency: int | None = Field(None, ge=1, description="actors (model stages) or parallel tasks (CPU stages)")
    num_cpus: float | None = Field(None, gt=0, description="CPUs per worker (default: the stage's declared resources)")
    num_gpus: float | None = Field(None, ge=0, description="GPUs per worker (default: the stage's declared resources)")
    batch_size: int = Field(1, ge=1, description="videos per actor call")


class ExecutorConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: Literal["inprocess", "ray"] = Field("inprocess", description="where stages run")
    address: str | None = Field(
        None, description="Ray cluster to join: 'auto', 'ray://head:10001', or none for a local one"
    )
    num_cpus: int | None = Field(None, ge=1, description="CPUs of a local Ray instance (default: all)")
    quarantine_after: int = Field(
        3, ge=1, description="attempts that die with their worker before a video is quarantined"
    )
    stages: dict[str, StageOptions] = Field(default_factory=dict, description="per-stage Ray scheduling")
    lease_ttl_s: float = Field(
        60.0,
        gt=0,
        description="a slot's lease (one run computes it, others wait) lapses this long after its holder stops "
        "renewing it",
    )
    progress_interval_s: float = Field(
        0.5, ge=0, description="seconds between progress reports from inside one stage's work on one video"
    )


class RunConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    store: str = Field(description="artifact store root: a directory or a pyarrow.fs URI")
    corpus: str = Field(description="a directory of videos, a glob pattern, or a manifest file")
    fingerprint: Literal["auto", "stat", "sample", "full"] = Field(
        "auto",
        description="how a source video is recognised as unchanged: stat (size and time), sample (plus a hash "
        "of its first and last 64 KiB), full (a hash of all of it); auto: sample on object stores, stat on local disks",
    )
    plugins: tuple[str, ...] = Field((), description="modules to import before building stages")
    executor: ExecutorConfig = ExecutorConfig()
    stages: dict[str, dict[str, Any] | None] = Field(description="stage name -> its parameters, in run order")


@dataclass(frozen=True)
class LoadedConfig:
    """A validated config, its file, and its stages with validated parameters."""

    path: str
    run: RunConfig
    stages: tuple[StageSpec, ...]

    def resolved(self) -> dict[str, Any]:
        """The config as it runs: every stage's parameters with defaults filled in (credentials in the store
        URI are redacted, since this is what run records keep)."""
        from pipeline.store import redact_uri

        data = self.run.model_dump(mode="json")
        data["store"] = redact_uri(data["store"])
        data["stages"] = {s.name: s.params.model_dump(mode="json") for s in self.stages}
        return data


def _format_errors(path: str, prefix: str, error: ValidationError, model: type[BaseModel], raw: Any) -> list[str]:
    """One line per error, each with the file and the key's dotted path; an unknown key gets the nearest
    allowed key at its place as a suggestion."""
    lines = []
    for item in error.errors():
        parts = [*(prefix.split(".") if prefix else []), *(str(p) for p in item["loc"])]
        loc = ".".join(parts)
        if item["type"] == "extra_forbidden":
            allowed = _keys_at(model, tuple(item["loc"])[:-1], raw)
            hint = registry.did_you_mean(str(item["loc"][-1]), allowed) if allowed else ""
            lines.append(f"{path}: {loc}: unknown key{hint}")
        else:
            message = item["msg"].removeprefix("Value error, ")
            lines.append(f"{path}: {loc}: {message} (got {item.get('input')!r})")
    return lines


def _keys_at(model: type[BaseModel], loc: tuple[Any, ...], raw: Any) -> list[str]:
    """The keys ``model`` allows in the mapping at ``loc`` of the ``raw`` input (nested models, mappings of
    models such as ``executor.stages``, and a backend section whose ``name`` picks its model)."""
    current: Any = model
    for part in loc:
        raw = raw.get(part) if isinstance(raw, dict) else None
        if isinstance(current, dict):  # a mapping's key: the value's model
            current = current["value"]
            continue
        field = current.model_fields.get(str(part))
        if field is None:
            return []
        backends = getattr(current, "registry", None)
        if part == "backend" and backends is not None:
            name = raw.get("name", backends.default) if isinstance(raw, dict) else backends.default
            if name not in backends.modules:
                return []
            current = backends.params_class(name)
            continue
        current = model_in(field.annotation)
        if current is None:
            return []
    return sorted(current.model_fields) if isinstance(current, type) and issubclass(current, BaseModel) else []


def model_in(annotation: Any) -> Any:
    """The pydantic model an annotation holds (``Model``, ``Model | None``), or ``{"value": Model}`` for a
    ``dict[str, Model]``; None for anything else."""
    from typing import get_args, get_origin

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if get_origin(annotation) is dict:
        value = model_in(get_args(annotation)[1])
        return {"value": value} if value is not None else None
    for argument in get_args(annotation):
        found = model_in(argument)
        if found is not None:
            return found
    return None


def _resolve_path(value: str, base: str) -> str:
    if "://" in value or os.path.isabs(value):
        return value
    return os.path.normpath(os.path.join(base, value))


def load_config(path: str) -> LoadedConfig:
    """Read, validate and resolve a run config; raise ConfigError listing every error, each naming the file
    and the key (with a suggestion for a misspelt key, stage or backend)."""
    try:
        with open(path) as f:
            raw = yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError(f"config file {path!r} does not exist") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of keys (store, corpus, stages, ...)")
    errors: list[str] = []
    run: RunConfig | None = None
    try:
        run = RunConfig.model_validate(raw)
    except ValidationError as exc:
        errors += _format_errors(path, "", exc, RunConfig, raw)
    plugins = raw.get("plugins") or ()
    for module in plugins if isinstance(plugins, list | tuple) else ():
        try:
            importlib.import_module(str(module))
        except ImportError as exc:
            errors.append(f"{path}: plugins: cannot import {module!r}: {exc}")
    stages = raw.get("stages")
    if run is not None and not run.stages:
        errors.append(f"{path}: stages: list at least one stage")
    specs = []
    for name, params in (stages if isinstance(stages, dict) else {}).items():
        try:
            cls = registry.get(str(name))
        except KeyError as exc:
            errors.append(f"{path}: stages.{name}: {exc.args[0]}")
            continue
        if params is not None and not isinstance(params, dict):
            continue  # reported by RunConfig's own check above
        try:
            specs.append(StageSpec(cls=cls, params=cls.Params.model_validate(params or {})))
        except ValidationError as exc:
            errors += _format_errors(path, f"stages.{name}", exc, cls.Params, params or {})
    if errors or run is None:
        raise ConfigError("\n".join(errors))
    base = os.path.dirname(os.path.abspath(path))
    run = run.model_copy(update={"store": _resolve_path(run.store, base), "corpus": _resolve_path(run.corpus, base)})
    return LoadedConfig(path=os.path.abspath(path), run=run, stages=tuple(specs))


def _merged(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``overrides`` applied key by key, nested mappings merged rather than replaced."""
    out = dict(base)
    for key, value in overrides.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def with_stage(loaded: LoadedConfig, name: str, overrides: dict[str, Any] | None = None) -> LoadedConfig:
    """The config with stage ``name`` added (default parameters) or its parameters updated by ``overrides``.

    For commands that run one stage on top of a user's config (exports), so the cache key is the
    same as if the user had written those parameters.
    """
    cls = registry.get(name)
    stages = {s.name: s.params.model_dump() for s in loaded.stages}
    params = _merged(stages.get(name, {}), overrides or {})
    try:
        validated = cls.Params.model_validate(params)
    except ValidationError as exc:
        raise ConfigError("\n".join(_format_errors(loaded.path, f"stages.{name}", exc, cls.Params, params))) from None
    specs = [s for s in loaded.stages if s.name != name]
    position = next((i for i, s in enumerate(loaded.stages) if s.name == name), len(specs))
    specs.insert(position, StageSpec(cls=cls, params=validated))
    return LoadedConfig(path=loaded.path, run=loaded.run, stages=tuple(specs))
