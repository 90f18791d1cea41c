"""What every ``compose`` command shares: logging set-up, loading a config, exiting with a message."""

from __future__ import annotations

import logging
import sys
from typing import Annotated, Any, NoReturn

import typer

from pipeline.config import LoadedConfig

ConfigArg = Annotated[str, typer.Argument(help="run config YAML, e.g. configs/local.yaml")]
ProgressOption = Annotated[
    bool | None, typer.Option("--progress/--no-progress", help="progress bars (default: when stderr is a terminal)")
]
VerboseOption = Annotated[bool, typer.Option("--verbose", "-v", help="log debug messages")]


def setup_logging(verbose: bool) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    logger = logging.getLogger("compose")
    logger.handlers[:] = [handler]
    logger.setLevel(logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False


def die(message: str, code: int = 2) -> NoReturn:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def load(config_path: str) -> LoadedConfig:
    """The validated config, or exit 2 with every error it holds."""
    from pipeline.config import ConfigError, load_config

    try:
        return load_config(config_path)
    except ConfigError as exc:
        die(str(exc))


def parse_assignments(assignments: list[str]) -> dict[str, Any]:
    """``["a.b=1", "c=true"]`` -> ``{"a": {"b": 1}, "c": True}``; values are read as YAML."""
    import yaml

    out: dict[str, Any] = {}
    for item in assignments:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            die(f"--set takes KEY=VALUE (for example include_failed=true), got {item!r}")
        target = out
        *parents, leaf = key.split(".")
        for part in parents:
            target = target.setdefault(part, {})
        target[leaf] = yaml.safe_load(raw)
    return out
