"""Choosing the executor a run uses (Ray when an address is given or the config asks for it, else
in-process), and running a Ray driver under a supervisor.

Ray ends its driver process at once, without a Python exception, when the node's raylet dies (a killed
Ray process, the machine out of memory): nothing after that point runs, so such a run would end with
exit code 1 and no word. ``run_supervised`` runs the driver in a child process; when the child ends
without handing back its summary, the parent says what happened and what finished.
"""

from __future__ import annotations

import multiprocessing
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from pipeline.config import LoadedConfig, load_config
from pipeline.executor import Executor, InProcessExecutor
from pipeline.store import StoreError
from pipeline.summary import RunSummary


def make_executor(config: LoadedConfig, address: str | None = None, **options: Any) -> Executor:
    """``address`` "local" starts a local Ray instance, "auto" joins this machine's cluster, ``ray://...``
    connects a client; None follows ``executor.kind`` of the config. ``options`` go to the executor
    (``force``, ``only``, ``progress``)."""
    if uses_ray(config, address):
        from pipeline.ray_executor import RayExecutor

        return RayExecutor(config, address=None if address == "local" else address, **options)
    return InProcessExecutor(config, **options)


def uses_ray(config: LoadedConfig, address: str | None) -> bool:
    return address is not None or config.run.executor.kind == "ray"


class InvalidRun(Exception):
    """The supervised driver could not start the run: its corpus or stage graph is invalid (the message says how)."""


@dataclass
class DriverLost(Exception):
    """The supervised driver process ended without handing back its run's summary."""

    exit_code: int | None


def _drive(
    config_path: str, address: str | None, options: dict[str, Any], logs: tuple[bool, str | None], results: Connection
) -> None:
    """The child process of ``run_supervised``: the run itself; its summary (or why it could not run) goes back."""
    from pipeline.console import setup_logging
    from pipeline.corpus import CorpusError
    from pipeline.graph import GraphError

    setup_logging(*logs)
    try:
        try:
            executor = make_executor(load_config(config_path), address=address, **options)
        except (CorpusError, GraphError, ValueError) as exc:
            results.send(("invalid", str(exc)))
            return
        results.send(("summary", executor.run().to_json()))
    except StoreError as exc:
        results.send(("store_error", str(exc)))
    except KeyboardInterrupt:  # the parent got the same Ctrl-C and ends the run; no traceback from here
        pass
    finally:
        results.close()


def run_supervised(
    config: LoadedConfig, address: str | None, logs: tuple[bool, str | None] = (False, None), **options: Any
) -> RunSummary:
    """Run the config's Ray driver in a child process (``config.path`` is loaded again there; ``logs`` are
    ``setup_logging``'s arguments) and return its summary; raise ``DriverLost`` when the child ended without
    one, ``StoreError`` when the store failed, ``InvalidRun`` when the corpus or the stage graph is invalid."""
    context = multiprocessing.get_context("spawn")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_drive, args=(config.path, address, options, logs, send), name="compose-driver")
    child.start()
    send.close()
    try:
        try:
            kind, value = receive.recv()
        except EOFError:
            child.join()
            raise DriverLost(child.exitcode) from None
        child.join()
    except KeyboardInterrupt:  # the child got the same Ctrl-C: let it end, then end too
        child.join(timeout=30)
        raise
    if kind == "store_error":
        raise StoreError(value)
    if kind == "invalid":
        raise InvalidRun(value)
    return RunSummary.from_json(value)
