"""Per-stage counters and timings of one run, the store's per-stage status, and how both are printed."""

from __future__ import annotations

import bisect
from dataclasses import asdict, dataclass, field
from typing import Any


def plural(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


SHOWN_VIDEOS = 8
"""Videos named per verdict; the others are counted."""
SHOWN_FAILURES = 50
"""Failures a run's summary and ``compose status`` keep with their messages; the others are counted
(``compose status --all-failures`` lists them all)."""
CORPUS = "(corpus)"


@dataclass
class VerdictTally:
    """How many videos got a verdict, and the first ``SHOWN_VIDEOS`` of them by id: bounded, whatever the corpus."""

    count: int = 0
    videos: list[str] = field(default_factory=list)

    def add(self, video_id: str) -> None:
        self.count += 1
        if len(self.videos) < SHOWN_VIDEOS or video_id < self.videos[-1]:
            bisect.insort(self.videos, video_id)
            del self.videos[SHOWN_VIDEOS:]


Verdicts = dict[str, dict[str, VerdictTally]]
"""``verdicts[stage][verdict]``: the videos (done or cached) with that verdict (``VideoContext.verdict``)."""


def add_verdict(verdicts: Verdicts, stage: str, verdict: str, video_id: str | None) -> None:
    verdicts.setdefault(stage, {}).setdefault(verdict, VerdictTally()).add(video_id or CORPUS)


def verdicts_from_json(data: dict[str, dict[str, Any]]) -> Verdicts:
    """Verdicts as ``to_json`` wrote them (or as lists of video ids, as summaries written before the tallies)."""
    return {
        stage: {
            verdict: VerdictTally(len(t), sorted(t)[:SHOWN_VIDEOS]) if isinstance(t, list) else VerdictTally(**t)
            for verdict, t in by_verdict.items()
        }
        for stage, by_verdict in data.items()
    }


def describe_verdicts(by_verdict: dict[str, VerdictTally]) -> str:
    """One stage's verdicts in words: counts, and the videos of each verdict but the most common."""
    ranked = sorted(by_verdict.items(), key=lambda item: (-item[1].count, item[0]))
    if len(ranked) == 1 and ranked[0][1].videos == [CORPUS]:
        return ranked[0][0]
    parts = [f"{ranked[0][1].count} {ranked[0][0]}"]
    for verdict, tally in ranked[1:]:
        more = tally.count - len(tally.videos)
        shown = ", ".join(tally.videos) + (f" and {more} more" if more > 0 else "")
        parts.append(f"{tally.count} {verdict} ({shown})")
    return "; ".join(parts)


def verdict_lines(verdicts: Verdicts) -> list[str]:
    return [f"{stage}: {describe_verdicts(by_verdict)}" for stage, by_verdict in verdicts.items()]


def failure_lines(failures: list[Failure], total: int, more: str = "") -> list[str]:
    """A line per failure kept, and one counting the ``total - len(failures)`` that were not."""
    lines = [f"FAILED {f.stage} {f.video_id or CORPUS} [{f.code}]: {f.message}" for f in failures]
    if total > len(failures):
        lines.append(
            f"... and {plural(total - len(failures), 'more failure')} "
            f"(`compose status CONFIG --all-failures` lists every one{more})"
        )
    return lines


@dataclass
class StageCounters:
    done: int = 0
    cached: int = 0
    failed: int = 0
    blocked: int = 0
    seconds: float = 0.0
    frames: int = 0
    failures_by_code: dict[str, int] = field(default_factory=dict)

    def add_failure(self, code: str) -> None:
        self.failed += 1
        self.failures_by_code[code] = self.failures_by_code.get(code, 0) + 1


@dataclass
class Failure:
    stage: str
    video_id: str | None
    code: str
    message: str


@dataclass
class RunSummary:
    run_id: str
    videos: int
    stages: dict[str, StageCounters]
    failures: list[Failure] = field(default_factory=list)
    """The first ``SHOWN_FAILURES`` failures of the run: the driver's memory and ``summary.json`` stay bounded
    however much of a corpus fails; ``failures_total`` counts them all (and ``StageCounters`` by code)."""
    failures_total: int = 0
    seconds: float = 0.0
    verdicts: Verdicts = field(default_factory=dict)
    shard: str | None = None
    """``"I/N"`` for a run over one shard of the corpus (its corpus-level stages are left for an unsharded run)."""
    skipped_corpus_stages: list[str] = field(default_factory=list)

    @property
    def all_cached(self) -> bool:
        return all(c.done == 0 and c.failed == 0 and c.blocked == 0 for c in self.stages.values())

    @property
    def failed(self) -> bool:
        return self.failures_total > 0

    def add_failure(self, failure: Failure) -> None:
        self.failures_total += 1
        if len(self.failures) < SHOWN_FAILURES:
            self.failures.append(failure)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunSummary:
        return cls(
            run_id=data["run_id"],
            videos=data["videos"],
            stages={name: StageCounters(**counters) for name, counters in data["stages"].items()},
            failures=[Failure(**failure) for failure in data["failures"]],
            failures_total=data.get("failures_total", len(data["failures"])),
            seconds=data["seconds"],
            verdicts=verdicts_from_json(data["verdicts"]),
            shard=data.get("shard"),
            skipped_corpus_stages=data.get("skipped_corpus_stages", []),
        )

    def render(self) -> str:
        videos = plural(self.videos, "video") + (f" (shard {self.shard})" if self.shard else "")
        notes = (
            [
                f"not run in a shard: {', '.join(self.skipped_corpus_stages)} (corpus-level; run without --shard once "
                "every shard has finished, which finds their work cached)"
            ]
            if self.skipped_corpus_stages
            else []
        )
        if self.all_cached:
            return "\n".join([f"{videos}, all cached ({self.seconds:.2f} s)", *verdict_lines(self.verdicts), *notes])
        header = f"{'stage':<14}{'done':>6}{'cached':>8}{'failed':>8}{'blocked':>9}{'s/video':>10}{'frames/s':>10}"
        lines = [f"run {self.run_id}: {videos} in {self.seconds:.1f} s", header]
        for name, c in self.stages.items():
            per_video = f"{c.seconds / c.done:.2f}" if c.done else "-"
            fps = f"{c.frames / c.seconds:.1f}" if c.frames and c.seconds > 0 else "-"
            lines.append(f"{name:<14}{c.done:>6}{c.cached:>8}{c.failed:>8}{c.blocked:>9}{per_video:>10}{fps:>10}")
        lines += verdict_lines(self.verdicts)
        lines += failure_lines(self.failures, self.failures_total, "; the counts by stage are above")
        return "\n".join(lines + notes)


@dataclass
class StageStatus:
    done: int = 0
    failed: int = 0
    pending: int = 0


@dataclass
class StatusReport:
    """Per stage, how many videos are done / failed / pending for a config as it is now, and why each failure failed."""

    videos: int
    stages: dict[str, StageStatus]
    failures: list[Failure] = field(default_factory=list)
    """The failures read with their messages (all of them, or the first ``SHOWN_FAILURES``)."""
    failures_total: int = 0
    verdicts: Verdicts = field(default_factory=dict)

    def render(self) -> str:
        lines = [plural(self.videos, "video"), f"{'stage':<14}{'done':>6}{'failed':>8}{'pending':>9}"]
        for name, s in self.stages.items():
            lines.append(f"{name:<14}{s.done:>6}{s.failed:>8}{s.pending:>9}")
        lines += verdict_lines(self.verdicts)
        lines += failure_lines(self.failures, self.failures_total)
        return "\n".join(lines)
