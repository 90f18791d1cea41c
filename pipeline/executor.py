"""Executors: the in-process one here; the Ray one in ``pipeline.ray_executor``. Same semantics.

Videos stream through the per-video stages depth-first (all stages of one video, then the next),
so memory does not grow with the corpus; corpus-level stages run last, in the driver, over every
video that finished their inputs. A stage's ``setup`` runs only when it first has work, so a fully
cached run loads no model. The driver walks the corpus in groups of bounded size (``pipeline.groups``:
the whole corpus when it is small, hash buckets spilled to a temporary folder when it is not); per
group, which videos are fully cached is decided from the stages' state index listings
(``pipeline.index``), and only the others are run (or sent to Ray), ``run_batch`` videos at a time.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterable, Iterator
from datetime import UTC, datetime

from pipeline import layout
from pipeline.config import LoadedConfig
from pipeline.corpus import VideoItem
from pipeline.display import RunDisplay
from pipeline.groups import GROUP_VIDEOS, CorpusGroups
from pipeline.index import StateIndex
from pipeline.plan import Plan, Slot
from pipeline.progress import ProgressSink
from pipeline.runner import Outcome, StageRunner
from pipeline.summary import Failure, RunSummary, StageCounters, add_verdict


class Executor:
    """What both executors share: the plan, stage selection, run records and the summary."""

    run_batch = GROUP_VIDEOS
    """Videos still to run handed to ``video_outcomes`` at a time: what the driver holds of them."""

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
        runner = StageRunner(plan, self.force, None)
        index = runner.index
        groups = CorpusGroups(plan.config.run.corpus, index, self.video_stages, self.shard)
        summary = RunSummary(
            run_id=run_id,
            videos=groups.count,
            stages={n: StageCounters() for n in names},
            shard=None if self.shard is None else f"{self.shard[0]}/{self.shard[1]}",
            skipped_corpus_stages=self.skipped_corpus_stages,
        )
        started = time.perf_counter()
        run_path = layout.run_dir(plan.store.root, run_id)
        plan.store.ensure_dir(run_path)
        plan.store.write_json_atomic(layout.join(run_path, "config.json"), plan.config.resolved())
        kept = plan.graph.read_directly(self.corpus_stages)
        done_keys: dict[str, dict[str, str]] = {n: {} for n in self.video_stages if n in kept}
        """The finished videos' keys of the stages a corpus-level stage reads (only those: nothing per video
        is kept for a run without corpus-level stages)."""
        display = RunDisplay(groups.count, self.progress, self.on_progress)
        runner.progress = display.progress
        for name in self.video_stages:
            index.ensure_built(name)
        try:
            for outcomes, marked in self.walk(runner, groups):
                self._mark_cached(index, outcomes, marked)
                for outcome in outcomes:
                    record(summary, outcome)
                    finished = outcome.state in ("done", "cached") and outcome.stage in done_keys
                    if finished and outcome.video_id is not None and outcome.key is not None:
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

    def walk(self, runner: StageRunner, groups: CorpusGroups) -> Iterator[tuple[list[Outcome], set[str]]]:
        """Every video's outcomes with the stages the index already marks done for it: per group the fully
        cached videos at once, the others run ``run_batch`` at a time."""
        batch: dict[str, tuple[VideoItem, set[str]]] = {}

        def run_batch() -> Iterator[tuple[list[Outcome], set[str]]]:
            videos = [video for video, _ in batch.values()]
            for outcomes in self.video_outcomes(runner, videos):
                marked = batch[outcomes[0].video_id][1] if outcomes and outcomes[0].video_id in batch else set()
                yield outcomes, marked
            batch.clear()

        for group in groups:
            for video in group.videos:
                slots = self.plan.video_slots(video)
                done = {n: e for n in self.video_stages if (e := group.done(n, video.video_id, slots[n].key))}
                marked = set(done)
                if len(marked) == len(self.video_stages) and not self.force & marked:
                    vid = video.video_id
                    yield [Outcome(n, vid, "cached", slots[n].key, verdict=e.verdict) for n, e in done.items()], marked
                else:
                    batch[video.video_id] = (video, marked)
            if len(batch) >= self.run_batch:
                yield from run_batch()
        if batch:
            yield from run_batch()

    @staticmethod
    def _mark_cached(index: StateIndex, outcomes: list[Outcome], marked: set[str]) -> None:
        """Mark the cached slots the index missed (a run ended between a record and its marker)."""
        for o in outcomes:
            if o.state == "cached" and o.video_id is not None and o.key is not None and o.stage not in marked:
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
        summary.add_failure(Failure(outcome.stage, outcome.video_id, outcome.code or "error", outcome.message or ""))


def progress_line(summary: RunSummary, stages: list[str]) -> str:
    parts = []
    for name in stages:
        c = summary.stages[name]
        fps = f" {c.frames / c.seconds:.0f}fps" if c.seconds > 0 else ""
        parts.append(f"{name} {c.done}d/{c.cached}c/{c.failed}f{fps}")
    return " | ".join(parts)
