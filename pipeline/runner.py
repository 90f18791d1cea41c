"""Running one stage for one video (or for the corpus): the semantics every executor shares.

A slot is skipped when its completion record holds its key (unless forced). Otherwise the runner
takes the slot's lease (``pipeline.lease``: a run that finds another holding it waits for that
result instead), its directory is cleared, the stage runs, and the completion record is written last. Failures are
per slot: a ``StageError`` keeps its code, any other exception is recorded as ``error`` with its
traceback. Every attempt is counted in ``<key>.attempts.json`` beside the slot before it starts and
the count is removed when the attempt ends normally, so only attempts that died with their process
(a crash, a kill, an out-of-memory) accumulate; after ``quarantine_after`` of them the slot is
quarantined with the reason instead of being tried again, until it is forced or its key changes.
"""

from __future__ import annotations

import functools
import logging
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Literal

from pipeline import layout
from pipeline.artifact import ArtifactDir
from pipeline.corpus import VideoItem
from pipeline.index import StateIndex
from pipeline.lease import SlotLease
from pipeline.plan import Plan, Slot
from pipeline.progress import ProgressSink, reporting
from pipeline.stage import CorpusContext, Inputs, StageError, StageSpec, VideoContext
from pipeline.store import StoreError

log = logging.getLogger("compose")
QUARANTINED = "quarantined"

OutcomeState = Literal["done", "cached", "failed", "blocked"]


@dataclass
class Outcome:
    stage: str
    video_id: str | None
    state: OutcomeState
    key: str | None = None
    seconds: float = 0.0
    frames: int = 0
    code: str | None = None
    message: str | None = None
    verdict: str | None = None


class FinishedSlots(Mapping[str, ArtifactDir]):
    """``video_id -> ArtifactDir`` of one upstream stage's finished slots, each made when it is asked for:
    a corpus-level stage over a million videos holds their keys (about 100 bytes a video), not an
    ``ArtifactDir`` per video and upstream (about 300 bytes more each)."""

    def __init__(self, plan: Plan, spec: StageSpec, keys: dict[str, str]):
        self.plan, self.spec, self.finished = plan, spec, keys

    def __getitem__(self, video_id: str) -> ArtifactDir:
        return self.plan.artifacts(self.plan.slot_at(self.spec, video_id, self.finished[video_id]))

    def __contains__(self, video_id: object) -> bool:
        return video_id in self.finished

    def __iter__(self) -> Iterator[str]:
        return iter(self.finished)

    def __len__(self) -> int:
        return len(self.finished)


class StageRunner:
    """Executes slots of a plan; stages are set up lazily, once, on their first real work."""

    def __init__(self, plan: Plan, force: set[str], progress: ProgressSink | None = None):
        self.plan = plan
        self.force = force
        self.progress = progress
        self.settings = plan.config.run.executor
        """``quarantine_after``, ``lease_ttl_s``, ``progress_interval_s``: the run config's, in every worker."""
        self.index = StateIndex(plan.store)
        self._ready: set[str] = set()
        self._unusable: dict[str, StageError] = {}
        """Stages whose setup failed with a StageError (a model that cannot be loaded): their later videos fail
        with the same error at once, instead of trying (and waiting on a model hub) once per video."""

    def run_video(self, video: VideoItem, keys: dict[str, str], stage_names: list[str]) -> list[Outcome]:
        """Run ``stage_names`` (in graph order) for one video; ``keys`` gains each finished stage's key."""
        outcomes = []
        for name in stage_names:
            spec = self.plan.graph.by_name[name]
            upstream = spec.cls.upstream()
            if any(u not in keys for u in upstream):
                outcomes.append(Outcome(name, video.video_id, "blocked"))
                continue
            slot = self.plan.video_slot(spec, video, keys)
            inputs = {
                u: self.plan.artifacts(self.plan.slot_at(self.plan.graph.by_name[u], video.video_id, keys[u]))
                for u in upstream
            }
            reader = Inputs(inputs, spec.cls.inputs, f"stage {name!r}")
            outcome = self.execute(slot, functools.partial(VideoContext, video, reader), {u: keys[u] for u in upstream})
            if outcome.state in ("done", "cached"):
                keys[name] = slot.key
            outcomes.append(outcome)
        return outcomes

    def run_corpus(
        self, name: str, inputs: dict[str, dict[str, str]], corpus_slots: dict[str, Slot]
    ) -> tuple[Outcome, Slot]:
        """Run a corpus-level stage over the finished inputs ``inputs[stage][video_id] = key``."""
        plan = self.plan
        spec = plan.graph.by_name[name]
        slot = plan.corpus_slot(spec, inputs)

        def context(out: ArtifactDir) -> CorpusContext:
            artifacts: dict[str, Mapping[str, ArtifactDir]] = {}
            for upstream, ids in inputs.items():
                upstream_spec = plan.graph.by_name[upstream]
                if upstream_spec.cls.scope == "corpus":
                    artifacts[upstream] = {layout.CORPUS_SCOPE_DIR: plan.artifacts(corpus_slots[upstream])}
                else:
                    artifacts[upstream] = FinishedSlots(plan, upstream_spec, ids)
            per_video = (ids for upstream, ids in inputs.items() if plan.graph.by_name[upstream].cls.scope != "corpus")
            video_ids = sorted(set().union(*per_video))
            return CorpusContext(video_ids=video_ids, slots=artifacts, output=out, declared=spec.cls.inputs)

        # Per-video upstreams by their count only: the slot's key already hashes their {video_id: key} map,
        # which written out would grow the record by about 50 bytes a video and upstream.
        recorded = {
            upstream: keys if plan.graph.by_name[upstream].cls.scope == "corpus" else {"videos": len(keys)}
            for upstream, keys in inputs.items()
        }
        return self.execute(slot, context, recorded), slot

    def execute(
        self,
        slot: Slot,
        make_context: Callable[[ArtifactDir], VideoContext | CorpusContext],
        recorded_inputs: dict[str, Any],
    ) -> Outcome:
        forced = slot.spec.name in self.force
        if not forced and (cached := self._cached(slot)) is not None:
            return cached
        ttl_s = self.settings.lease_ttl_s
        lease = SlotLease(self.plan.store, slot.path, ttl_s)
        waited = False
        while (holder := lease.acquire()) is not None:
            if not waited:
                log.info(
                    "%s for %s is being computed by another run (%s, process %s); waiting for it",
                    slot.spec.name,
                    slot.video_id or "the corpus",
                    holder.get("host"),
                    holder.get("pid"),
                )
                waited = True
            time.sleep(min(1.0, ttl_s / 10.0))
            if not forced and (cached := self._cached(slot)) is not None:
                return cached
        try:
            if not forced and (cached := self._cached(slot)) is not None:  # finished while we took the lease
                return cached
            return self._execute_leased(slot, make_context, recorded_inputs, forced)
        finally:
            lease.release()

    def _cached(self, slot: Slot) -> Outcome | None:
        """The slot's outcome when its completion record holds its key, else None."""
        completed = self.plan.completion(slot)
        if completed is None:
            return None
        return Outcome(slot.spec.name, slot.video_id, "cached", key=slot.key, verdict=completed.get("verdict"))

    def _execute_leased(
        self,
        slot: Slot,
        make_context: Callable[[ArtifactDir], VideoContext | CorpusContext],
        recorded_inputs: dict[str, Any],
        forced: bool,
    ) -> Outcome:
        """``execute`` for a slot whose lease this runner holds."""
        plan, name = self.plan, slot.spec.name
        previous = plan.failure(slot) or {}
        if not forced and previous.get("code") == QUARANTINED:
            return self._failed(slot, QUARANTINED, previous.get("message", ""), None, write=False)
        attempts_path = slot.path + ".attempts.json"
        died = 0 if forced else int((plan.store.read_json(attempts_path) or {}).get("died", 0))
        if died >= self.settings.quarantine_after:
            message = (
                f"quarantined after {died} attempts that ended with their worker process (crash, kill or "
                f"out of memory); fix the input or the stage, then rerun with --force --stage {name}"
            )
            plan.store.delete_file(attempts_path)
            return self._failed(slot, QUARANTINED, message, None)
        self._clear(slot, plan.completion(slot) if forced else None, bool(previous))
        if name in self._unusable:
            error = self._unusable[name]
            return self._failed(slot, error.code, error.message, None)
        plan.store.write_json_atomic(attempts_path, {"died": died + 1})
        started = time.perf_counter()
        try:
            if name not in self._ready:
                try:
                    plan.stages[name].setup()
                except StageError as exc:
                    self._unusable[name] = exc
                    raise
                self._ready.add(name)
            ctx = make_context(plan.artifacts(slot))
            stage = plan.stages[name]
            with reporting(name, slot.video_id, self.progress, self.settings.progress_interval_s):
                if isinstance(ctx, VideoContext):
                    stage.process(ctx)
                else:
                    stage.process_corpus(ctx)
            written = ctx.output.sizes()
            missing = sorted(a.name for a in slot.spec.cls.outputs if a.name not in written and not a.is_folder)
            if missing:
                raise RuntimeError(f"stage {name!r} finished without writing its declared outputs {missing}")
        except StageError as exc:
            plan.store.delete_file(attempts_path)
            return self._failed(slot, exc.code, exc.message, None)
        except StoreError:  # the store itself, not this video: the run cannot go on
            raise
        except Exception as exc:  # noqa: BLE001  (deliberate: any stage bug fails this slot only, with its traceback)
            plan.store.delete_file(attempts_path)
            return self._failed(slot, "error", f"{type(exc).__name__}: {exc}", traceback.format_exc())
        except BaseException:  # an interrupt (Ctrl-C, SystemExit) ends the run; it is no crash of this slot
            plan.store.delete_file(attempts_path)
            raise
        seconds = time.perf_counter() - started
        plan.store.write_json_atomic(
            layout.join(slot.path, layout.COMPLETE_RECORD),
            {
                "key": slot.key,
                "stage": name,
                "version": slot.spec.cls.version,
                "video_id": slot.video_id,
                "params": slot.spec.params.model_dump(mode="json"),
                "inputs": recorded_inputs,
                "outputs": ctx.output.sizes(),
                "frames": ctx.frames,
                "verdict": ctx.verdict,
            },
        )
        if slot.video_id is not None:
            self.index.mark_done(name, slot.video_id, slot.key, ctx.verdict)
        plan.store.delete_file(attempts_path)
        return Outcome(
            name, slot.video_id, "done", key=slot.key, seconds=seconds, frames=ctx.frames, verdict=ctx.verdict
        )

    def _failed(self, slot: Slot, code: str, message: str, tb: str | None, write: bool = True) -> Outcome:
        name = slot.spec.name
        # Debug only: the run's summary says each failure once, with its code and what to do.
        log.debug("%s failed for %s [%s]: %s", name, slot.video_id or "the corpus", code, message)
        if write:
            plan = self.plan
            previous = plan.failure(slot) or {}
            plan.store.reset_dir(slot.path)
            plan.store.write_json_atomic(
                layout.join(slot.path, layout.FAILED_RECORD),
                {
                    "key": slot.key,
                    "stage": name,
                    "video_id": slot.video_id,
                    "code": code,
                    "message": message,
                    "attempts": int(previous.get("attempts", 0)) + 1,
                    "traceback": tb,
                },
            )
            if slot.video_id is not None:
                self.index.mark_failed(name, slot.video_id, slot.key)
        return Outcome(name, slot.video_id, "failed", key=slot.key, code=code, message=message)

    def _clear(self, slot: Slot, complete: dict[str, Any] | None, failed: bool) -> None:
        """Empty the slot's folder, its index markers first (so a done marker never outlives its record):
        ``complete`` is its completion record (only a forced slot can have one), ``failed`` whether it has a
        failure record."""
        if slot.video_id is not None:
            self.index.unmark(slot.spec.name, slot.video_id, slot.key, complete, failed)
        self.plan.store.reset_dir(slot.path)

    def teardown(self) -> None:
        for name in sorted(self._ready):
            try:
                self.plan.stages[name].teardown()
            except Exception:  # deliberate: a failing teardown must not hide the run's result
                log.exception("teardown of stage %s failed", name)
        self._ready.clear()
