"""``compose status``: what the store holds for the current config, without running anything.

Keys are recomputed from the config and the corpus exactly as a run would, so "done" means "a run
now would find this cached", and a video whose source or parameters changed shows as pending. A
stage's state comes from one listing of its state index (``pipeline.index``) where it is built, else
from each slot's records.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from pipeline import layout
from pipeline.artifact import ArtifactDir
from pipeline.config import LoadedConfig
from pipeline.groups import CorpusGroups
from pipeline.index import StateIndex
from pipeline.plan import Plan, Slot
from pipeline.stage import StageSpec
from pipeline.summary import SHOWN_FAILURES, Failure, StageStatus, StatusReport, add_verdict


def walk_slots(
    plan: Plan, groups: CorpusGroups | None = None
) -> Iterator[tuple[StageSpec, str | None, Slot | None, str, dict[str, Any] | None]]:
    """Every slot of the config as it is now, with its state: (stage, video id, slot, state, completion
    record when done: only its verdict where the index said so).

    Per-video stages come first, group by group (``groups``: the corpus walked in bounded memory, made here
    when not given); a corpus-level stage's slot depends on which videos finished its inputs, so it follows
    them, with video id None, and is None ("pending") while no video has them.
    """
    video_stages = [s.name for s in plan.graph.video_stages]
    if groups is None:
        groups = CorpusGroups(plan.config.run.corpus, StateIndex(plan.store), video_stages)
    kept = plan.graph.read_directly([s.name for s in plan.graph.corpus_stages])
    done_keys: dict[str, dict[str, str]] = {name: {} for name in video_stages if name in kept}
    for group in groups:
        for video in group.videos:
            for name, video_slot in plan.video_slots(video).items():
                if group.listings[name] is None:  # an index not built yet: the slot's own records
                    state, record = plan.state_and_record(video_slot)
                else:
                    entry = group.entry(name, video.video_id, video_slot.key)
                    state = "pending" if entry is None else entry.state
                    record = {"verdict": entry.verdict} if entry is not None and entry.state == "done" else None
                yield video_slot.spec, video.video_id, video_slot, state, record
                if state == "done" and name in done_keys:
                    done_keys[name][video.video_id] = video_slot.key
    corpus_keys: dict[str, str] = {}
    for spec in plan.graph.corpus_stages:
        inputs = plan.corpus_inputs(spec, done_keys, corpus_keys)
        slot = None if inputs is None else plan.corpus_slot(spec, inputs)
        state, record = ("pending", None) if slot is None else plan.state_and_record(slot)
        yield spec, None, slot, state, record
        if slot is not None and state == "done":
            corpus_keys[spec.name] = slot.key


def collect_status(config: LoadedConfig, all_failures: bool = False) -> StatusReport:
    """The store's state for ``config``: counts per stage and state, verdicts, and the failures with their
    messages: the first ``SHOWN_FAILURES`` (each is one read of its record; the rest are counted) or,
    with ``all_failures``, every one."""
    plan = Plan(config)
    groups = CorpusGroups(config.run.corpus, StateIndex(plan.store), [s.name for s in plan.graph.video_stages])
    report = StatusReport(videos=groups.count, stages={s.name: StageStatus() for s in plan.graph.order})
    for spec, _, slot, state, record in walk_slots(plan, groups):
        counts = report.stages[spec.name]
        setattr(counts, state, getattr(counts, state) + 1)
        if record is not None and (verdict := record.get("verdict")) and slot is not None:
            add_verdict(report.verdicts, spec.name, verdict, slot.video_id)
        if state == "failed" and slot is not None:
            report.failures_total += 1
            if all_failures or len(report.failures) < SHOWN_FAILURES:
                record = plan.failure(slot) or {}
                report.failures.append(
                    Failure(spec.name, slot.video_id, record.get("code", "error"), record.get("message", ""))
                )
    return report


def finished_artifacts(config: LoadedConfig, stage: str) -> dict[str, ArtifactDir]:
    """The finished outputs of ``stage`` for its current cache keys: video id -> artifacts, or
    ``{"_corpus": artifacts}`` for a corpus-level stage (empty when it has not finished)."""
    plan = Plan(config)
    return {
        video_id or layout.CORPUS_SCOPE_DIR: plan.artifacts(slot)
        for spec, video_id, slot, state, _ in walk_slots(plan)
        if spec.name == stage and state == "done" and slot is not None
    }
