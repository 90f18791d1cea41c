"""``compose status``: what the store holds for the current config, without running anything.

Keys are recomputed from the config and the corpus exactly as a run would, so "done" means "a run
now would find this cached", and a video whose source or parameters changed shows as pending.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pipeline.config import LoadedConfig
from pipeline.plan import Plan
from pipeline.store import ArtifactDir
from pipeline.summary import Failure, plural


@dataclass
class StageStatus:
    done: int = 0
    failed: int = 0
    pending: int = 0


@dataclass
class StatusReport:
    videos: int
    stages: dict[str, StageStatus]
    failures: list[Failure] = field(default_factory=list)

    def render(self) -> str:
        lines = [plural(self.videos, "video"), f"{'stage':<14}{'done':>6}{'failed':>8}{'pending':>9}"]
        for name, s in self.stages.items():
            lines.append(f"{name:<14}{s.done:>6}{s.failed:>8}{s.pending:>9}")
        for f in self.failures:
            lines.append(f"FAILED {f.stage} {f.video_id or '(corpus)'} [{f.code}]: {f.message}")
        return "\n".join(lines)


def collect_status(config: LoadedConfig) -> StatusReport:
    plan = Plan(config)
    report = StatusReport(videos=len(plan.videos), stages={s.name: StageStatus() for s in plan.graph.order})
    done_keys: dict[str, dict[str, str]] = {s.name: {} for s in plan.graph.video_stages}
    for video in plan.videos:
        for name, slot in plan.video_slots(video).items():
            if _count(plan, slot, report) == "done":
                done_keys[name][video.video_id] = slot.key
    corpus_keys: dict[str, str] = {}
    for spec in plan.graph.corpus_stages:
        inputs = plan.corpus_inputs(spec, done_keys, corpus_keys)
        if inputs is None:
            report.stages[spec.name].pending += 1
            continue
        slot = plan.corpus_slot(spec, inputs)
        if _count(plan, slot, report) == "done":
            corpus_keys[spec.name] = slot.key
    return report


def _count(plan: Plan, slot, report: StatusReport) -> str:
    state = plan.state(slot)
    counts = report.stages[slot.spec.name]
    setattr(counts, state, getattr(counts, state) + 1)
    if state == "failed":
        record = plan.failure(slot) or {}
        report.failures.append(
            Failure(slot.spec.name, slot.video_id, record.get("code", "error"), record.get("message", ""))
        )
    return state


def finished_artifacts(config: LoadedConfig, stage: str) -> dict[str, ArtifactDir]:
    """The finished outputs of ``stage`` for its current cache keys: video id -> artifacts, or
    ``{"_corpus": artifacts}`` for a corpus-level stage (empty when it has not finished)."""
    plan = Plan(config)
    done_keys: dict[str, dict[str, str]] = {s.name: {} for s in plan.graph.video_stages}
    out: dict[str, ArtifactDir] = {}
    for video in plan.videos:
        for name, slot in plan.video_slots(video).items():
            if plan.completion(slot) is not None:
                done_keys[name][video.video_id] = slot.key
                if name == stage:
                    out[video.video_id] = plan.artifacts(slot)
    corpus_keys: dict[str, str] = {}
    for spec in plan.graph.corpus_stages:
        inputs = plan.corpus_inputs(spec, done_keys, corpus_keys)
        if inputs is None:
            continue
        slot = plan.corpus_slot(spec, inputs)
        if plan.completion(slot) is not None:
            corpus_keys[spec.name] = slot.key
            if spec.name == stage:
                out["_corpus"] = plan.artifacts(slot)
    return out

