"""Progress inside one slot: stages and backends say how far they are; the executor shows it.

A stage (or the backend it calls) reports from its loop with ``advance(done, total)``, or wraps the
loop in ``track(items)``; neither needs the context passed down, and both cost nothing when no one
listens. The runner opens a ``reporting`` scope around each slot with the executor's sink: in
process a progress bar, on Ray a call to the driver's ``ProgressActor``. Events are throttled to one
per ``interval_s`` per slot (plus the last one), so a slot that ends within the interval shows
nothing and a slow one moves visibly.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Sized
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class ProgressEvent:
    """How far one stage is for one video (``video_id`` None: a corpus-level stage)."""

    stage: str
    video_id: str | None
    done: int
    total: int
    unit: str
    elapsed_s: float

    @property
    def eta_s(self) -> float | None:
        """Seconds left at the rate so far, or None before there is a rate."""
        if self.done <= 0 or self.total <= 0:
            return None
        return self.elapsed_s * max(self.total - self.done, 0) / self.done


ProgressSink = Callable[[ProgressEvent], None]


class _Reporter:
    def __init__(self, stage: str, video_id: str | None, sink: ProgressSink, interval_s: float):
        self.stage, self.video_id, self.sink, self.interval_s = stage, video_id, sink, interval_s
        self.started = self.last = time.monotonic()
        self.emitted = False

    def advance(self, done: int, total: int, unit: str) -> None:
        now = time.monotonic()
        finished = done >= total
        if now - self.last < self.interval_s and not (finished and self.emitted):
            return
        self.last, self.emitted = now, True
        self.sink(ProgressEvent(self.stage, self.video_id, done, total, unit, now - self.started))


_current: ContextVar[_Reporter | None] = ContextVar("compose_progress", default=None)


@contextmanager
def reporting(stage: str, video_id: str | None, sink: ProgressSink | None, interval_s: float) -> Iterator[None]:
    """Within this scope ``advance`` reports to ``sink`` as ``stage`` for ``video_id`` (no sink: nowhere)."""
    token = _current.set(_Reporter(stage, video_id, sink, interval_s) if sink is not None else None)
    try:
        yield
    finally:
        _current.reset(token)


def advance(done: int, total: int, unit: str = "frames") -> None:
    """Report that ``done`` of ``total`` units of the current slot's work are finished."""
    reporter = _current.get()
    if reporter is not None:
        reporter.advance(done, total, unit)


def track(items: Iterable[T], total: int | None = None, unit: str = "frames") -> Iterator[T]:
    """Yield ``items``, reporting each one finished (``total`` defaults to ``len(items)``)."""
    count = total if total is not None else len(items) if isinstance(items, Sized) else 0
    for done, item in enumerate(items, start=1):
        yield item
        advance(done, max(count, done), unit)
