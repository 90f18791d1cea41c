"""Run configuration: a YAML file validated into frozen, typed objects.

Top-level keys::

    store: ../runs/local        # artifact store root: a directory or any pyarrow.fs URI (s3://...)
    corpus: ../data/demo/manifest.csv   # a directory of videos, a glob, or a manifest file
    seed: 0                     # the seed every stage derives its randomness from
    plugins: []                 # extra modules to import; they may register stages
    executor: {kind: inprocess}
    stages:                     # the stages to run, each with its own parameters
      decode: {max_frames: 300, long_side: 640}

Relative paths in ``store`` and ``corpus`` are relative to the directory of the config file.
An unknown or mistyped key anywhere is an error that names the key and the file.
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


class RunConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    store: str = Field(description="artifact store root: a directory or a pyarrow.fs URI")
    corpus: str = Field(description="a directory of videos, a glob pattern, or a manifest file")
    seed: int = Field(0, description="seed from which every stage derives its randomness")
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


def _format_errors(path: str, prefix: str, error: ValidationError) -> str:
    lines = []
    for item in error.errors():
        parts = [*(prefix.split(".") if prefix else []), *(str(p) for p in item["loc"])]
        loc = ".".join(parts)
        if item["type"] == "extra_forbidden":
            lines.append(f"{path}: {loc}: unknown key")
        else:
            lines.append(f"{path}: {loc}: {item['msg']} (got {item.get('input')!r})")
    return "\n".join(lines)


def _resolve_path(value: str, base: str) -> str:
    if "://" in value or os.path.isabs(value):
        return value
    return os.path.normpath(os.path.join(base, value))


def load_config(path: str) -> LoadedConfig:
    """Read, validate and resolve a run config; raise ConfigError naming the file and the key."""
    try:
        with open(path) as f:
            raw = yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError(f"config file {path!r} does not exist") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of keys (store, corpus, stages, ...)")
    try:
        run = RunConfig.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(_format_errors(path, "", exc)) from None
    base = os.path.dirname(os.path.abspath(path))
    run = run.model_copy(update={"store": _resolve_path(run.store, base), "corpus": _resolve_path(run.corpus, base)})
    for module in run.plugins:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ConfigError(f"{path}: plugins: cannot import {module!r}: {exc}") from None
    if not run.stages:
        raise ConfigError(f"{path}: stages: list at least one stage")
    specs = []
    for name, params in run.stages.items():
        try:
            cls = registry.get(name)
        except KeyError as exc:
            raise ConfigError(f"{path}: stages.{name}: {exc.args[0]}") from None
        try:
            validated = cls.Params.model_validate(params or {})
        except ValidationError as exc:
            raise ConfigError(_format_errors(path, f"stages.{name}", exc)) from None
        specs.append(StageSpec(cls=cls, params=validated))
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
        raise ConfigError(_format_errors(loaded.path, f"stages.{name}", exc)) from None
    specs = [s for s in loaded.stages if s.name != name]
    position = next((i for i, s in enumerate(loaded.stages) if s.name == name), len(specs))
    specs.insert(position, StageSpec(cls=cls, params=validated))
    return LoadedConfig(path=loaded.path, run=loaded.run, stages=tuple(specs))
