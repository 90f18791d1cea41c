"""Executors: the in-process one here; the Ray one in ``pipeline.ray_executor``. Same semantics.

Videos stream through the per-video stages depth-first (all stages of one video, then the next),
so memory does not grow with the corpus; corpus-level stages run last, in the driver, over every
video that finished their inputs. A stage's ``setup`` runs only when it first has work, so a fully
cached run loads no model.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterable
from datetime import UTC, datetime

from pipeline import layout
from pipeline.config import LoadedConfig
from pipeline.display import RunDisplay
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
    ):
        self.plan = Plan(config)
        graph = self.plan.graph
        self.force = graph.downstream(force) if force else set()
        self.selected = graph.upstream(only) if only else {s.name for s in graph.order}
        self.progress = progress
        self.on_progress = on_progress
        """Called with every progress event from inside a slot (besides the display): for tools and tests."""
        self.video_stages = [s.name for s in graph.video_stages if s.name in self.selected]
        self.corpus_stages = [s.name for s in graph.corpus_stages if s.name in self.selected]

    def run(self) -> RunSummary:
        plan = self.plan
        run_id = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ") + "-" + uuid.uuid4().hex[:6]
        names = self.video_stages + self.corpus_stages
        summary = RunSummary(run_id=run_id, videos=len(plan.videos), stages={n: StageCounters() for n in names})
        started = time.perf_counter()
        run_path = layout.run_dir(plan.store.root, run_id)
        plan.store.ensure_dir(run_path)
        plan.store.write_json_atomic(layout.join(run_path, "config.json"), plan.config.resolved())
        done_keys: dict[str, dict[str, str]] = {n: {} for n in self.video_stages}
        display = RunDisplay(len(plan.videos), self.progress, self.on_progress)
        runner = StageRunner(plan, self.force, display.progress)
        try:
            for outcomes in self.video_outcomes(runner):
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

    def video_outcomes(self, runner: StageRunner) -> Iterable[list[Outcome]]:
        """Per video, the outcomes of its per-video stages, as each video finishes."""
        raise NotImplementedError


class InProcessExecutor(Executor):
    """Runs every slot in the calling process, one video at a time."""

    def video_outcomes(self, runner: StageRunner) -> Iterable[list[Outcome]]:
        for video in self.plan.videos:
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
