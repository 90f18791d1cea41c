"""What every ``compose`` command shares: logging set-up, loading a config, exiting with a message."""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from typing import Annotated, Any, NoReturn

import typer

from pipeline.config import LoadedConfig

ConfigArg = Annotated[str, typer.Argument(help="run config YAML, e.g. configs/local.yaml")]
ProgressOption = Annotated[
    bool | None, typer.Option("--progress/--no-progress", help="progress bars (default: when stderr is a terminal)")
]
VerboseOption = Annotated[
    bool, typer.Option("--verbose", "-v", help="show debug messages, third-party warnings among them")
]
LogFileOption = Annotated[
    str | None, typer.Option("--log-file", help="also write every message, debug level included, to this file")
]


def setup_logging(verbose: bool, log_file: str | None = None) -> None:
    """This project's messages on stderr (info, or debug with ``verbose``) and, with ``log_file``, all of them
    in that file. Third-party warnings (Python's ``warnings``) go to the debug level: shown only with
    ``verbose`` and in the log file, so a normal run prints only what this project has to say."""
    console = logging.StreamHandler(sys.stderr)
    console.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    console.setLevel(logging.DEBUG if verbose else logging.INFO)
    handlers: list[logging.Handler] = [console]
    if log_file:
        to_file = logging.FileHandler(log_file)
        to_file.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        to_file.setLevel(logging.DEBUG)
        handlers.append(to_file)
    logger = logging.getLogger("compose")
    for previous in logger.handlers:
        previous.close()
    logger.handlers[:] = handlers
    logger.setLevel(logging.DEBUG)
    logger.propagate = False
    logging.captureWarnings(True)
    third_party = logging.getLogger("py.warnings")
    third_party.handlers[:] = [h for h in handlers if h is not console or verbose]
    third_party.setLevel(logging.DEBUG)
    third_party.propagate = False


OverwriteOption = Annotated[bool, typer.Option(help="write over an existing --out (refused without it)")]


def refuse_existing(out: str, overwrite: bool) -> None:
    """Exit 2 when ``out`` is a file or a folder holding anything and ``overwrite`` is not given: every
    command that writes ``--out`` treats an existing one the same way (``compose export`` included)."""
    import os

    taken = os.path.isfile(out) or (os.path.isdir(out) and any(os.scandir(out)))
    if taken and not overwrite:
        die(f"{out} exists; pass --overwrite to replace it")


def video_lines(total: int | None = None) -> Callable[[dict[str, Any]], None]:
    """A line on stderr for each video a long command has written, ``[3/16] <video_id> (12.4 s)``, the
    seconds since the first call's start; ``total`` where it is known beforehand."""
    start, done = time.monotonic(), 0

    def line(row: dict[str, Any]) -> None:
        nonlocal done
        done += 1
        of = f"/{total}" if total else ""
        typer.echo(f"[{done}{of}] {row['video_id']} ({time.monotonic() - start:.1f} s)", err=True)

    return line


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
