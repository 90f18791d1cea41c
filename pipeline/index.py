"""The state index: which (video, key) slots of a stage are done or failed, from one listing of the stage.

Reading a slot's state from its records costs one or two reads per (stage, video); on an object store
that is millions of requests for a large corpus. Beside the slots, every per-video stage keeps an
index folder of empty markers whose names say the state (``pipeline.layout``)::

    <stage>/_index/<video_id>~<key>~done[~<verdict, percent-encoded>]
    <stage>/_index/<video_id>~<key>~failed
    <stage>/_index/_BUILT            the index holds every finished slot of the stage

so ``compose status`` and a run's plan read a stage's state for the whole corpus with one listing
(one request per 1,000 markers). The runner keeps it true: a slot's markers are removed before the
slot is cleared and written after its completion or failure record, so a "done" marker always names
a complete slot. A crash between a record and its marker can only leave a finished slot unmarked,
and the next run that finds the slot finished marks it. The index is derived data: a stage without
``_BUILT`` (a store written before the index, or its ``_index`` folder deleted) is read slot by slot
until a run rebuilds it from the records. Deleting slot folders by hand: delete ``_index`` with them.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal
from urllib.parse import quote, unquote

from pipeline import layout
from pipeline.store import Store

log = logging.getLogger("compose")

BUILT = "_BUILT"
SEPARATOR = "~"  # never in a video id (``pipeline.corpus``) or a key (hex)

MarkerState = Literal["done", "failed"]


@dataclass(frozen=True)
class Entry:
    state: MarkerState
    verdict: str | None = None


def marker_name(video_id: str, key: str, state: MarkerState, verdict: str | None = None) -> str:
    name = SEPARATOR.join((video_id, key, state))
    return name + SEPARATOR + quote(verdict, safe="") if verdict else name


def parse_marker(name: str) -> tuple[tuple[str, str], Entry] | None:
    parts = name.split(SEPARATOR)
    if len(parts) not in (3, 4) or parts[2] not in ("done", "failed"):
        return None
    verdict = unquote(parts[3]) if len(parts) == 4 else None
    return (parts[0], parts[1]), Entry(parts[2], verdict)  # type: ignore[arg-type]  # checked just above


def keep(entries: dict[tuple[str, str], Entry], slot: tuple[str, str], entry: Entry) -> None:
    """Add ``entry`` to ``entries`` unless the slot already has a done one (a done marker wins)."""
    if slot not in entries or entry.state == "done":
        entries[slot] = entry


class StateIndex:
    """The index folders of one store; ``listing`` reads a stage's once per instance."""

    def __init__(self, store: Store):
        self.store = store
        self._listings: dict[str, dict[tuple[str, str], Entry] | None] = {}
        self._folders_made: set[str] = set()

    def folder(self, stage: str) -> str:
        return layout.index_dir(self.store.root, stage)

    def listing(self, stage: str) -> dict[tuple[str, str], Entry] | None:
        """``(video_id, key) -> Entry`` of every marked slot of ``stage``, or None while its index is not
        built (read the slots' records instead). A done marker wins over a failed one."""
        if stage not in self._listings:
            entries: dict[tuple[str, str], Entry] = {}
            built = self.scan(stage, lambda slot, entry: keep(entries, slot, entry))
            self._listings[stage] = entries if built else None
        return self._listings[stage]

    def scan(self, stage: str, sink: Callable[[tuple[str, str], Entry], None]) -> bool:
        """Hand every marker of ``stage`` to ``sink`` as it is listed (nothing kept here: the run's driver
        sorts them into its groups); whether the index is built."""
        built = False
        for name in self.store.iter_files(self.folder(stage)):
            if name == BUILT:
                built = True
            elif (parsed := parse_marker(name)) is not None:
                sink(*parsed)
        return built

    def is_built(self, stage: str) -> bool:
        return self.listing(stage) is not None if stage in self._listings else self.store.exists(self._built(stage))

    def _built(self, stage: str) -> str:
        return layout.join(self.folder(stage), BUILT)

    def mark_done(self, stage: str, video_id: str, key: str, verdict: str | None) -> None:
        self._put(stage, marker_name(video_id, key, "done", verdict))

    def mark_failed(self, stage: str, video_id: str, key: str) -> None:
        self._put(stage, marker_name(video_id, key, "failed"))

    def unmark(self, stage: str, video_id: str, key: str, complete: dict[str, Any] | None, failed: bool) -> None:
        """Remove the slot's markers: the done one when it has a completion record ``complete`` (whose verdict
        the marker's name carries), the failed one when it has a failure record."""
        names = [marker_name(video_id, key, "done", complete.get("verdict"))] if complete is not None else []
        for name in names + ([marker_name(video_id, key, "failed")] if failed else []):
            self.store.delete_file(layout.join(self.folder(stage), name))

    def _put(self, stage: str, name: str) -> None:
        if stage not in self._folders_made:
            self.store.ensure_dir(self.folder(stage))
            self._folders_made.add(stage)
        self.store.write_bytes_atomic(layout.join(self.folder(stage), name), b"")

    def ensure_built(self, stage: str) -> None:
        """Build ``stage``'s index from its slots' records unless it is built (once per store and stage; a
        stage without slots yet only gets its ``_BUILT`` marker)."""
        if self.is_built(stage):
            return
        stage_dir = layout.join(self.store.root, stage)
        records = [
            path
            for path in self.store.iter_files(stage_dir, recursive=True)
            if path.endswith((layout.COMPLETE_RECORD, layout.FAILED_RECORD))
            and not path.startswith((layout.INDEX_DIR + "/", layout.CORPUS_SCOPE_DIR + "/"))
        ]
        if records:
            log.info(
                "indexing the %d finished slots of stage %s (once: a store from before the index)", len(records), stage
            )
        for path in records:
            parts = path.split("/")
            if len(parts) != 3:
                continue
            video_id, key, record = parts
            if record == layout.COMPLETE_RECORD:
                done = self.store.read_json(layout.join(stage_dir, path))
                if done is not None and done.get("key") == key:
                    self.mark_done(stage, video_id, key, done.get("verdict"))
            else:
                self.mark_failed(stage, video_id, key)
        self._put(stage, BUILT)
        self._listings.pop(stage, None)
