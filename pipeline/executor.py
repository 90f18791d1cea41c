"""Executors: the in-process one here; the Ray one in ``pipeline.ray_executor``. Same semantics.

Videos stream through the per-video stages depth-first (all stages of one video, then the next),
so memory does not grow with the corpus; corpus-level stages run last, in the driver, over every
video that finished their inputs. A stage's ``setup`` runs only when it first has work, so a fully
cached run loads no model. Which videos are fully cached is decided first, in the driver, from one
listing of each stage's state index (``pipeline.index``): only the others are run (or sent to Ray).
"""

from __future__ import annotations

import itertools
import time
import uuid
from collections.abc import Iterable
from datetime import UTC, datetime

from pipeline import layout
from pipeline.config import LoadedConfig
from pipeline.corpus import VideoItem, in_shard
from pipeline.display import RunDisplay
from pipeline.index import StateIndex
from pipeline.plan import Plan, Slot
from pipeline.progress import ProgressSink
from pipeline.runner import Outcome, StageRunner
from pipeline.summary import Failure, RunSummary, StageCounters, add_verdict


class Executor:
    """What both executors share: the plan, stage selection, run records and the summary."""

    def __init__(
        self,
        config: LoadedConfig,
        force: set[str] | None = None,
        only: set[str] | None = None,
        progress: bool | None = None,
        on_progress: ProgressSink | None = None,
        shard: tuple[int, int] | None = None,
    ):
        """``shard`` ``(I, N)``: run the per-video stages of the I-th of N hash shards of the corpus only."""
        self.plan = Plan(config)
        self.shard = shard
        if shard is not None:
            self.plan.videos = [v for v in self.plan.videos if in_shard(v.video_id, shard)]
        graph = self.plan.graph
        self.force = graph.downstream(force) if force else set()
        self.selected = graph.upstream(only) if only else {s.name for s in graph.order}
        self.progress = progress
        self.on_progress = on_progress
        """Called with every progress event from inside a slot (besides the display): for tools and tests."""
        self.video_stages = [s.name for s in graph.video_stages if s.name in self.selected]
        self.corpus_stages = [s.name for s in graph.corpus_stages if s.name in self.selected and shard is None]
        self.skipped_corpus_stages = [s.name for s in graph.corpus_stages if s.name in self.selected and shard]

    def run(self) -> RunSummary:
        plan = self.plan
        run_id = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ") + "-" + uuid.uuid4().hex[:6]
        names = self.video_stages + self.corpus_stages
        summary = RunSummary(
            run_id=run_id,
            videos=len(plan.videos),
            stages={n: StageCounters() for n in names},
            shard=None if self.shard is None else f"{self.shard[0]}/{self.shard[1]}",
            skipped_corpus_stages=self.skipped_corpus_stages,
        )
        started = time.perf_counter()
        run_path = layout.run_dir(plan.store.root, run_id)
        plan.store.ensure_dir(run_path)
        plan.store.write_json_atomic(layout.join(run_path, "config.json"), plan.config.resolved())
        done_keys: dict[str, dict[str, str]] = {n: {} for n in self.video_stages}
        display = RunDisplay(len(plan.videos), self.progress, self.on_progress)
        runner = StageRunner(plan, self.force, display.progress)
        index = runner.index
        for name in self.video_stages:
            index.ensure_built(name)
        cached, pending = self.split_cached(index)
        try:
            for outcomes in itertools.chain(cached, self.video_outcomes(runner, pending)):
                self._mark_cached(index, outcomes)
                for outcome in outcomes:
                    record(summary, outcome)
                    if outcome.state in ("done", "cached") and outcome.video_id is not None and outcome.key is not None:
                        done_keys[outcome.stage][outcome.video_id] = outcome.key
                if outcomes and outcomes[0].video_id is not None:
                    display.video_finished(outcomes[0].video_id, outcomes, progress_line(summary, self.video_stages))
            corpus_slots: dict[str, Slot] = {}
            for name in self.corpus_stages:
                corpus_keys = {n: slot.key for n, slot in corpus_slots.items()}
                inputs = plan.corpus_inputs(plan.graph.by_name[name], done_keys, corpus_keys)
                if inputs is None:
                    summary.stages[name].blocked += 1
                    continue
                outcome, slot = runner.run_corpus(name, inputs, corpus_slots)
                record(summary, outcome)
                if outcome.state in ("done", "cached"):
                    corpus_slots[name] = slot
        finally:
            display.close()
            runner.teardown()
            summary.seconds = time.perf_counter() - started
            plan.store.write_json_atomic(layout.join(run_path, "summary.json"), summary.to_json())
        return summary

    def split_cached(self, index: StateIndex) -> tuple[list[list[Outcome]], list[VideoItem]]:
        """The cached outcomes of the videos whose selected stages the index marks done under their current
        keys (none when a stage is forced), and the other videos, still to run."""
        if self.force & set(self.video_stages):
            return [], list(self.plan.videos)
        cached: list[list[Outcome]] = []
        pending: list[VideoItem] = []
        for video in self.plan.videos:
            slots = self.plan.video_slots(video)
            outcomes = []
            for name in self.video_stages:
                if (entry := index.done(name, video.video_id, slots[name].key)) is None:
                    break
                outcomes.append(Outcome(name, video.video_id, "cached", key=slots[name].key, verdict=entry.verdict))
            if len(outcomes) == len(self.video_stages):
                cached.append(outcomes)
            else:
                pending.append(video)
        return cached, pending

    @staticmethod
    def _mark_cached(index: StateIndex, outcomes: list[Outcome]) -> None:
        """Mark the cached slots the index missed (a run ended between a record and its marker)."""
        for o in outcomes:
            if o.state != "cached" or o.video_id is None or o.key is None:
                continue
            if index.done(o.stage, o.video_id, o.key) is None:
                index.mark_done(o.stage, o.video_id, o.key, o.verdict)

    def video_outcomes(self, runner: StageRunner, videos: list[VideoItem]) -> Iterable[list[Outcome]]:
        """Per video of ``videos``, the outcomes of its per-video stages, as each video finishes."""
        raise NotImplementedError


class InProcessExecutor(Executor):
    """Runs every slot in the calling process, one video at a time."""

    def video_outcomes(self, runner: StageRunner, videos: list[VideoItem]) -> Iterable[list[Outcome]]:
        for video in videos:
            yield runner.run_video(video, {}, self.video_stages)


def record(summary: RunSummary, outcome: Outcome) -> None:
    counters = summary.stages[outcome.stage]
    if outcome.verdict is not None and outcome.state in ("done", "cached"):
        add_verdict(summary.verdicts, outcome.stage, outcome.verdict, outcome.video_id)
    if outcome.state == "done":
        counters.done += 1
        counters.seconds += outcome.seconds
        counters.frames += outcome.frames
    elif outcome.state == "cached":
        counters.cached += 1
    elif outcome.state == "blocked":
        counters.blocked += 1
    else:
        counters.add_failure(outcome.code or "error")
        summary.failures.append(
            Failure(outcome.stage, outcome.video_id, outcome.code or "error", outcome.message or "")
        )


def progress_line(summary: RunSummary, stages: list[str]) -> str:
    parts = []
    for name in stages:
        c = summary.stages[name]
        fps = f" {c.frames / c.seconds:.0f}fps" if c.seconds > 0 else ""
        parts.append(f"{name} {c.done}d/{c.cached}c/{c.failed}f{fps}")
    return " | ".join(parts)
