"""Per-slot leases: one process computes a slot at a time; any other that needs it waits for its result.

Before a runner clears a slot to compute it, it claims ``<slot>.lease.json`` beside it by creating the file
exclusively (``O_EXCL``: atomic on local and NFS file systems). The lease names its holder (host, process,
a token of its own) and an expiry the holder pushes forward from a thread every third of ``ttl_s`` while
the stage runs. A second run (or a Ray retry) that finds a live lease does not touch the slot: it waits
until the slot completes (its result is then used as cached) or the lease goes. A lease is taken over
when it has expired (its holder stopped renewing it: killed, frozen, cut off) or, on the same host, when
its holder's process is gone (a killed worker that Ray retries at once).

On object stores there is no exclusive create through pyarrow: the lease is written when absent and
read back, which narrows the race between two runs to the time between those calls but does not close
it; runs that share an object store should not start the same slot within a second of each other.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
import time
import uuid
from typing import Any

from pipeline.store import Store

log = logging.getLogger("compose")
SUFFIX = ".lease.json"
HOST = socket.gethostname()


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


class SlotLease:
    """The lease of one slot; ``acquire`` it, do the work, ``release`` it (also after a failure)."""

    def __init__(self, store: Store, slot_path: str, ttl_s: float):
        self.store = store
        self.path = slot_path + SUFFIX
        self.ttl_s = ttl_s
        self.token = uuid.uuid4().hex
        self._stop = threading.Event()
        self._renewer: threading.Thread | None = None

    def record(self) -> dict[str, Any]:
        return {"host": HOST, "pid": os.getpid(), "token": self.token, "expires": time.time() + self.ttl_s}

    def acquire(self) -> dict[str, Any] | None:
        """Claim the slot: None when it is now ours (renewed from then on), else the live holder's record
        (wait and try again)."""
        holder = self._claim()
        if holder is None:
            self._start_renewing()
        return holder

    def _claim(self) -> dict[str, Any] | None:
        if self._create():
            return None
        holder = self.store.read_json(self.path)
        if holder is None:  # gone in between, or still being written: one more try, else report it as held
            return None if self._create() else {"host": "?", "pid": 0, "token": "", "expires": time.time() + self.ttl_s}
        if self._stale(holder) and self._take_over(holder):
            return None
        return holder

    def release(self) -> None:
        self._stop.set()
        if self._renewer is not None:
            self._renewer.join()
            self._renewer = None
        current = self.store.read_json(self.path)
        if current is not None and current.get("token") == self.token:
            self.store.delete_file(self.path)

    def _create(self) -> bool:
        return self.store.create_exclusive(self.path, json.dumps(self.record(), sort_keys=True).encode())

    def _stale(self, holder: dict[str, Any]) -> bool:
        if float(holder.get("expires", 0)) < time.time():
            return True
        return holder.get("host") == HOST and not _process_alive(int(holder.get("pid", 0)))

    def _take_over(self, stale: dict[str, Any]) -> bool:
        """Replace a stale lease by ours, unless someone else took it over first."""
        if self.store.read_json(self.path) != stale:
            return False
        self.store.delete_file(self.path)
        taken = self._create()
        if taken:
            log.info(
                "took over the lease of %s from %s:%s (no longer alive)", self.path, stale.get("host"), stale.get("pid")
            )
        return taken

    def _start_renewing(self) -> None:
        self._stop.clear()
        self._renewer = threading.Thread(target=self._renew, name="compose-lease", daemon=True)
        self._renewer.start()

    def _renew(self) -> None:
        while not self._stop.wait(self.ttl_s / 3.0):
            try:
                current = self.store.read_json(self.path)
                if current is None or current.get("token") != self.token:
                    log.warning("lost the lease of %s to another run", self.path)
                    return
                self.store.write_json_atomic(self.path, self.record())
            except OSError as exc:  # the store is unreachable for a moment: the next renewal tries again
                log.debug("could not renew the lease of %s: %s", self.path, exc)
