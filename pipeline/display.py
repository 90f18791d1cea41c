"""What a run shows while it runs, on stderr.

On a terminal: a bar over the videos (with per-stage counts) and a bar inside the slot at work
(frames done of total, with the time left at the rate so far). Elsewhere (``--no-progress``, logs,
CI): one line per finished video, so a log says what finished and how, without bar redraws.
Progress events may come from another thread (the Ray executor's drain), hence the lock.
"""

from __future__ import annotations

import sys
import threading
from collections import Counter

from tqdm import tqdm

from pipeline.progress import ProgressEvent, ProgressSink
from pipeline.runner import Outcome

SLOT_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} {unit}{postfix}"


def describe_video(outcomes: list[Outcome]) -> str:
    """A finished video in a few words: the failures with their codes, then the other states counted."""
    failed = [f"{o.stage} failed [{o.code}]" for o in outcomes if o.state == "failed"]
    counts = Counter(o.state for o in outcomes if o.state != "failed")
    seconds = sum(o.seconds for o in outcomes)
    states = [f"{counts[s]} {s}" for s in ("done", "cached", "blocked") if counts[s]]
    return ", ".join(failed + states) + (f" ({seconds:.1f} s)" if seconds else "")


class RunDisplay:
    def __init__(self, videos: int, bars: bool | None, listener: ProgressSink | None = None):
        self.bars = sys.stderr.isatty() if bars is None else bars
        self.videos = videos
        self.listener = listener
        self.finished = 0
        self.lock = threading.Lock()
        self.video_bar: tqdm[None] | None = None
        self.slot_bar: tqdm[None] | None = None
        self.slot: tuple[str, str | None] | None = None
        if self.bars:
            self.video_bar = tqdm(total=videos, unit="video", desc="videos", leave=False, position=0)
            self.slot_bar = tqdm(total=1, leave=False, position=1, bar_format=SLOT_FORMAT, unit="frames")

    def progress(self, event: ProgressEvent) -> None:
        """A progress event from inside a slot (a ``ProgressSink``)."""
        if self.listener is not None:
            self.listener(event)
        if self.slot_bar is None:
            return
        with self.lock:
            bar = self.slot_bar
            if self.slot != (event.stage, event.video_id):
                self.slot = (event.stage, event.video_id)
                bar.set_description_str(f"{event.stage} {event.video_id or '(corpus)'}", refresh=False)
                bar.unit = event.unit
            bar.total = max(event.total, 1)
            bar.n = event.done
            eta = event.eta_s
            bar.set_postfix_str("" if eta is None else f"{eta:.0f} s left", refresh=False)
            bar.refresh()

    def video_finished(self, video_id: str, outcomes: list[Outcome], counts: str) -> None:
        with self.lock:
            self.finished += 1
            if self.video_bar is not None:
                self.video_bar.update(1)
                self.video_bar.set_postfix_str(counts)
            else:
                print(f"[{self.finished}/{self.videos}] {video_id}: {describe_video(outcomes)}", file=sys.stderr)

    def close(self) -> None:
        for bar in (self.slot_bar, self.video_bar):
            if bar is not None:
                bar.close()
