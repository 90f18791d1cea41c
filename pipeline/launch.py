"""Choosing the executor a run uses (Ray when an address is given or the config asks for it, else
in-process), and running a Ray driver under a supervisor.

Ray ends its driver process at once, without a Python exception, when the node's raylet dies (a killed
Ray process, the machine out of memory): nothing after that point runs, so such a run would end with
exit code 1 and no word. ``run_supervised`` runs the driver in a child process; when the child ends
without handing back its summary, the parent says what happened and what finished. A local Ray instance
that does not come up (Ray gives its node 30 s, which a loaded machine, or an instance that a killed run
left still shutting down, can exceed) is started again in a fresh child, before anything of the run ran.
"""

from __future__ import annotations

import logging
import multiprocessing
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from pipeline.config import LoadedConfig, load_config
from pipeline.executor import Executor, InProcessExecutor
from pipeline.store import StoreError
from pipeline.summary import RunSummary

log = logging.getLogger("compose")

LOCAL_RAY_STARTS = 3
"""How many fresh driver processes try to start a local Ray instance before the run gives up."""


def make_executor(config: LoadedConfig, address: str | None = None, **options: Any) -> Executor:
    """``address`` "local" starts a local Ray instance, "auto" joins this machine's cluster, ``ray://...``
    connects a client; None follows ``executor.kind`` of the config. ``options`` go to the executor
    (``force``, ``only``, ``progress``)."""
    if uses_ray(config, address):
        from pipeline.ray_executor import RayExecutor

        return RayExecutor(config, address=address, **options)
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
    from pipeline.ray_executor import RayStartError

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
    except RayStartError as exc:
        results.send(("ray_start_error", str(exc)))
    except KeyboardInterrupt:  # the parent got the same Ctrl-C and ends the run; no traceback from here
        pass
    finally:
        results.close()


def run_supervised(
    config: LoadedConfig, address: str | None, logs: tuple[bool, str | None] = (False, None), **options: Any
) -> RunSummary:
    """Run the config's Ray driver in a child process (``config.path`` is loaded again there; ``logs`` are
    ``setup_logging``'s arguments) and return its summary; raise ``DriverLost`` when the child ended without
    one, ``StoreError`` when the store failed, ``InvalidRun`` when the corpus or the stage graph is invalid,
    ``RayStartError`` when Ray could not be reached, or a local instance not started in ``LOCAL_RAY_STARTS``
    tries (each in a fresh child, whose end takes the half-started instance with it)."""
    from pipeline.ray_executor import RayStartError, cluster_address, start_advice

    cluster = cluster_address(config, address)
    tries = 1 if cluster else LOCAL_RAY_STARTS
    for attempt in range(1, tries + 1):
        kind, value = _drive_once(config, address, logs, options)
        if kind != "ray_start_error":
            break
        if attempt < tries:
            log.warning("%s; starting it again (try %d of %d)", value, attempt + 1, tries)
            time.sleep(2.0 * attempt)  # an instance still shutting down gets time to finish
    if kind == "ray_start_error":
        raise RayStartError(f"{value} ({tries} tries)" if tries > 1 else value, start_advice(cluster))
    if kind == "store_error":
        raise StoreError(value)
    if kind == "invalid":
        raise InvalidRun(value)
    return RunSummary.from_json(value)


def _drive_once(
    config: LoadedConfig, address: str | None, logs: tuple[bool, str | None], options: dict[str, Any]
) -> tuple[str, Any]:
    """One driver child process, to its end: what it handed back (``DriverLost`` when nothing)."""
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
    return kind, value
