"""The in-process executor: runs every stage for every video in this process, one video at a time.

Videos stream through the per-video stages depth-first (all stages of one video, then the next),
so memory does not grow with the corpus; corpus-level stages run last over every video that
finished their inputs. A stage's ``setup`` runs only when it first has work, so a fully cached run
loads no model.
"""

from __future__ import annotations

import logging
import time
import traceback
import uuid
from datetime import datetime, timezone

from tqdm import tqdm

from pipeline import layout
from pipeline.config import LoadedConfig
from pipeline.plan import Plan, Slot
from pipeline.stage import CorpusContext, StageError, VideoContext
from pipeline.summary import Failure, RunSummary, StageCounters

log = logging.getLogger("compose")


class InProcessExecutor:
    """Runs a plan in the calling process."""

    def __init__(self, config: LoadedConfig, force: set[str] | None = None, only: set[str] | None = None,
                 progress: bool | None = None):
        self.plan = Plan(config)
        graph = self.plan.graph
        self.force = graph.downstream(force) if force else set()
        self.selected = graph.upstream(only) if only else {s.name for s in graph.order}
        self.progress = progress
        self._ready: set[str] = set()
        self._corpus_slots: dict[str, Slot] = {}

    def run(self) -> RunSummary:
        plan = self.plan
        run_id = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ") + "-" + uuid.uuid4().hex[:6]
        specs = [s for s in plan.graph.order if s.name in self.selected]
        summary = RunSummary(run_id=run_id, videos=len(plan.videos), stages={s.name: StageCounters() for s in specs})
        started = time.perf_counter()
        run_path = layout.run_dir(plan.store.root, run_id)
        plan.store.ensure_dir(run_path)
        plan.store.write_json_atomic(layout.join(run_path, "config.json"), plan.config.resolved())
        video_specs = [s for s in specs if s.cls.scope == "video"]
        done_keys: dict[str, dict[str, str]] = {s.name: {} for s in video_specs}
        try:
            bar = tqdm(plan.videos, unit="video", disable=None if self.progress is None else not self.progress,
                       desc="videos", leave=False)
            for video in bar:
                keys: dict[str, str] = {}
                for spec in video_specs:
                    if any(u not in keys for u in spec.cls.inputs):
                        summary.stages[spec.name].blocked += 1
                        continue
                    bar.set_postfix_str(f"{video.video_id}: {spec.name}")
                    slot = plan.video_slot(spec, video, keys)
                    if self._execute(slot, summary, video=video, upstream=keys):
                        keys[spec.name] = slot.key
                        done_keys[spec.name][video.video_id] = slot.key
            for spec in (s for s in specs if s.cls.scope == "corpus"):
                self._run_corpus_stage(spec, done_keys, summary)
        finally:
            self._teardown()
            summary.seconds = time.perf_counter() - started
            plan.store.write_json_atomic(layout.join(run_path, "summary.json"), summary.to_json())
        return summary

    def _run_corpus_stage(self, spec, done_keys, summary) -> None:
        inputs: dict[str, dict[str, str]] = {}
        for upstream in spec.cls.inputs:
            upstream_spec = self.plan.graph.by_name[upstream]
            if upstream_spec.cls.scope == "corpus":
                if upstream not in self._corpus_slots:
                    summary.stages[spec.name].blocked += 1
                    return
                inputs[upstream] = {layout.CORPUS_SCOPE_DIR: self._corpus_slots[upstream].key}
            else:
                inputs[upstream] = dict(sorted(done_keys[upstream].items()))
        slot = self.plan.corpus_slot(spec, inputs)
        if self._execute(slot, summary, corpus_inputs=inputs):
            self._corpus_slots[spec.name] = slot

    def _ensure_setup(self, name: str) -> None:
        if name not in self._ready:
            self.plan.stages[name].setup()
            self._ready.add(name)

    def _teardown(self) -> None:
        for name in sorted(self._ready):
            try:
                self.plan.stages[name].teardown()
            except Exception:  # deliberate: a failing teardown must not hide the run's result
                log.exception("teardown of stage %s failed", name)
        self._ready.clear()

    def _contexts(self, slot: Slot, video=None, upstream=None, corpus_inputs=None):
        plan = self.plan
        output = plan.artifacts(slot)
        if slot.spec.cls.scope == "video":
            inputs = {
                name: plan.artifacts(plan.video_slot(plan.graph.by_name[name], video, upstream))
                for name in slot.spec.cls.inputs
            }
            return VideoContext(video=video, inputs=inputs, output=output)
        videos = [v for v in plan.videos if any(v.video_id in ids for ids in corpus_inputs.values())]
        inputs = {}
        for name, ids in corpus_inputs.items():
            upstream_spec = plan.graph.by_name[name]
            if upstream_spec.cls.scope == "corpus":
                inputs[name] = {layout.CORPUS_SCOPE_DIR: plan.artifacts(self._corpus_slots[name])}
            else:
                inputs[name] = {vid: plan.artifacts(plan.slot_at(upstream_spec, vid, key)) for vid, key in ids.items()}
        return CorpusContext(videos=videos, inputs=inputs, output=output)

    def _execute(self, slot: Slot, summary: RunSummary, video=None, upstream=None, corpus_inputs=None) -> bool:
        """Run one slot unless it is cached; True when its output is complete afterwards."""
        plan, name = self.plan, slot.spec.name
        counters = summary.stages[name]
        if name not in self.force and plan.completion(slot) is not None:
            counters.cached += 1
            return True
        previous = plan.failure(slot)
        attempts = (previous or {}).get("attempts", 0) + 1
        plan.store.reset_dir(slot.path)
        started = time.perf_counter()
        try:
            self._ensure_setup(name)
            ctx = self._contexts(slot, video, upstream, corpus_inputs)
            stage = plan.stages[name]
            if slot.spec.cls.scope == "video":
                stage.process(ctx)
            else:
                stage.process_corpus(ctx)
            missing = sorted(set(slot.spec.cls.outputs) - set(ctx.output.sizes()))
            if missing:
                raise RuntimeError(f"stage {name!r} finished without writing its declared outputs {missing}")
        except StageError as exc:
            self._fail(slot, summary, exc.code, exc.message, attempts, None)
            return False
        except Exception as exc:  # deliberate: any stage bug fails this video only, with its traceback
            self._fail(slot, summary, "error", f"{type(exc).__name__}: {exc}", attempts, traceback.format_exc())
            return False
        elapsed = time.perf_counter() - started
        counters.done += 1
        counters.seconds += elapsed
        counters.frames += ctx.frames
        plan.store.write_json_atomic(
            layout.join(slot.path, layout.COMPLETE_RECORD),
            {
                "key": slot.key,
                "stage": name,
                "version": slot.spec.cls.version,
                "video_id": slot.video_id,
                "params": slot.spec.params.model_dump(mode="json"),
                "inputs": {u: upstream[u] for u in slot.spec.cls.inputs} if video is not None else corpus_inputs,
                "outputs": ctx.output.sizes(),
                "frames": ctx.frames,
            },
        )
        return True

    def _fail(self, slot: Slot, summary: RunSummary, code: str, message: str, attempts: int, tb: str | None) -> None:
        name = slot.spec.name
        summary.stages[name].add_failure(code)
        summary.failures.append(Failure(stage=name, video_id=slot.video_id, code=code, message=message))
        log.warning("%s failed for %s [%s]: %s", name, slot.video_id or "the corpus", code, message)
        plan = self.plan
        plan.store.reset_dir(slot.path)
        plan.store.write_json_atomic(
            layout.join(slot.path, layout.FAILED_RECORD),
            {"key": slot.key, "stage": name, "video_id": slot.video_id, "code": code, "message": message,
             "attempts": attempts, "traceback": tb},
        )
