"""The Ray executor: Ray Data streaming over one row per video, with the in-process semantics.

Rows carry only the video's manifest fields, the keys of its finished stages and its outcomes
(small JSON strings), never frames. Each per-video stage is one Ray Data operator: stages that
load a model (they override ``setup``) or need GPUs run as an actor pool (``map_batches`` with a
callable class: the model loads once per actor); the others run as tasks. Errors are caught inside
the stage runner and travel in the row as outcomes, so no row is ever dropped (Ray Data's
``max_errored_blocks`` is never relied on). A worker that dies is restarted by Ray and its video
retried; the runner's attempt count quarantines a video that keeps killing its worker. Corpus-level
stages run in the driver afterwards, exactly as in-process.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from typing import Any

from pipeline.config import LoadedConfig, StageOptions
from pipeline.corpus import VideoItem
from pipeline.executor import Executor
from pipeline.plan import Plan
from pipeline.progress import ProgressEvent, ProgressSink
from pipeline.runner import Outcome, StageRunner
from pipeline.stage import Stage, StageSpec

log = logging.getLogger("compose")


class RayStartError(RuntimeError):
    """Ray could not be started (a local instance) or reached (a cluster's address): nothing of the run ran.
    ``advice`` says what to look at before running again."""

    def __init__(self, message: str, advice: str):
        super().__init__(message)
        self.advice = advice


def start_advice(cluster: str | None) -> str:
    """What to look at when Ray did not start (a local instance) or could not be reached (``cluster``)."""
    if cluster:
        return f"check that the cluster at {cluster} is up and that this is its address"
    return "wait until the machine is less busy (`ray stop` ends Ray processes left behind)"


def cluster_address(config: LoadedConfig, address: str | None) -> str | None:
    """The Ray cluster a run joins: ``address`` (from the command line) over the config's ``executor.address``;
    None, or "local" given on either, for a new local instance."""
    chosen = address if address is not None else config.run.executor.address
    return None if chosen == "local" else chosen


def uses_actor(spec: StageSpec, options: StageOptions) -> bool:
    gpus = options.num_gpus if options.num_gpus is not None else spec.resources.num_gpus
    return spec.cls.setup is not Stage.setup or gpus > 0


@dataclass(frozen=True)
class Operator:
    """Consecutive stages run by one Ray Data operator (one actor pool, or one task pool)."""

    stages: tuple[str, ...]
    actor: bool
    num_cpus: float
    num_gpus: float
    options: StageOptions
    size: int = 1
    """Actors in the pool (an actor operator), or tasks at once (None in ``options.concurrency``: Ray's choice)."""


class ProgressActor:
    """Collects the workers' progress events for the driver, which drains them (a Ray actor)."""

    def __init__(self) -> None:
        self.events: list[dict[str, Any]] = []

    def record(self, event: dict[str, Any]) -> None:
        self.events.append(event)

    def drain(self) -> list[dict[str, Any]]:
        events, self.events = self.events, []
        return events


class _Worker:
    """Stages inside a Ray worker: their own plan and runner, built once per process or actor; progress
    events go to the driver's ``ProgressActor`` when there is one."""

    def __init__(self, config: LoadedConfig, stages: tuple[str, ...], force: set[str], progress: Any = None):
        self.stages = list(stages)
        self.progress_actor = progress
        self.last_report: Any = None
        self.runner = StageRunner(Plan(config, videos=[]), force, self._report if progress is not None else None)

    def _report(self, event: ProgressEvent) -> None:
        if self.progress_actor is not None:
            self.last_report = self.progress_actor.record.remote(asdict(event))

    def process_row(self, row: dict[str, Any]) -> dict[str, Any]:
        import ray

        video = VideoItem(**json.loads(row["video"]))
        keys = json.loads(row["keys"])
        outcomes = json.loads(row["outcomes"])
        outcomes.extend(asdict(o) for o in self.runner.run_video(video, keys, self.stages))
        if self.last_report is not None:
            # One caller's calls run in order: once the last has run, the driver can drain all of this video's.
            try:
                ray.get(self.last_report)
            except ray.exceptions.RayActorError as error:  # progress must never fail a video: go on without it
                log.debug("progress events are no longer collected: %s", error)
                self.progress_actor = None
            self.last_report = None
        return {
            "video_id": row["video_id"],
            "video": row["video"],
            "keys": json.dumps(keys),
            "outcomes": json.dumps(outcomes),
        }


class StageActor(_Worker):
    """``map_batches`` callable class: the stage's model loads once per actor."""

    def __call__(self, batch: dict[str, Any]) -> dict[str, list[Any]]:
        rows = [self.process_row({k: batch[k][i] for k in batch}) for i in range(len(batch["video_id"]))]
        return {k: [r[k] for r in rows] for k in ("video_id", "video", "keys", "outcomes")}


_task_workers: dict[tuple[str, tuple[str, ...], tuple[str, ...], str], _Worker] = {}


def _run_task(
    row: dict[str, Any],
    config: LoadedConfig,
    stages: tuple[str, ...],
    force: set[str],
    progress: Any = None,
) -> dict[str, Any]:
    """``map`` function for stages without a model: a worker per process, reused across rows."""
    token = (json.dumps(config.resolved(), sort_keys=True), stages, tuple(sorted(force)), str(progress))
    if token not in _task_workers:
        _task_workers[token] = _Worker(config, stages, force, progress)
    return _task_workers[token].process_row(row)


class RayExecutor(Executor):
    """Runs the per-video stages as a Ray Data pipeline; joins a cluster when ``address`` is set."""

    run_batch = 16_384
    """Each batch is one Ray Data pipeline, whose actor pools start (and load their models) anew, so batches are
    large: about 8 MB of rows in the driver (a row is the video's manifest fields, about 0.5 KB)."""

    def __init__(self, config: LoadedConfig, address: str | None = None, **kwargs: Any):
        super().__init__(config, **kwargs)
        self.address = cluster_address(config, address)
        self.options = config.run.executor.stages
        self._progress_actor: Any = None
        unknown = sorted(set(self.options) - {s.name for s in self.plan.graph.order})
        if unknown:
            raise ValueError(f"{config.path}: executor.stages: unknown stage(s) {unknown}")

    def _init_ray(self) -> None:
        import ray

        if ray.is_initialized():
            return
        try:
            if self.address:
                ray.init(address=self.address, logging_level=logging.WARNING)
            else:
                ray.init(
                    address="local",
                    num_cpus=self.plan.config.run.executor.num_cpus,
                    include_dashboard=False,
                    logging_level=logging.WARNING,
                )
        except Exception as exc:  # Ray raises a bare Exception when its node does not come up in time
            where = f"reach the Ray cluster at {self.address}" if self.address else "start a local Ray instance"
            raise RayStartError(f"could not {where}: {type(exc).__name__}: {exc}", start_advice(self.address)) from exc

    def operators(self, cluster_cpus: float, videos: int | None = None) -> list[Operator]:
        """The Ray Data operators: consecutive stages with default scheduling and the same needs
        share one (one actor start-up and one model load per worker instead of one per stage);
        a stage with its own ``executor.stages`` entry gets an operator of its own.

        A CPU actor pool without ``concurrency`` gets as many actors as the cluster has room for
        (its CPUs over the pool's CPUs per actor, at most one per video), so videos run side by side.
        Every actor pool holds its CPUs for the whole run, so when the declared defaults ask for
        more CPUs than the cluster has (a laptop), they are scaled down to fit rather than leaving
        the pipeline waiting for resources that never come.
        """
        operators: list[Operator] = []
        for name in self.video_stages:
            spec = self.plan.graph.by_name[name]
            options = self.options.get(name, StageOptions())
            num_cpus = options.num_cpus if options.num_cpus is not None else spec.resources.num_cpus
            num_gpus = options.num_gpus if options.num_gpus is not None else spec.resources.num_gpus
            actor = uses_actor(spec, options)
            last = operators[-1] if operators else None
            if (
                last is not None
                and name not in self.options
                and last.stages[-1] not in self.options
                and (last.actor, last.num_gpus) == (actor, num_gpus)
            ):
                operators[-1] = Operator(last.stages + (name,), actor, max(last.num_cpus, num_cpus), num_gpus, options)
            else:
                operators.append(Operator((name,), actor, num_cpus, num_gpus, options))
        operators = [replace(op, size=self._pool_size(op, cluster_cpus, videos)) for op in operators]
        demand = sum(op.num_cpus * op.size for op in operators)
        if demand > cluster_cpus:
            scale = cluster_cpus / demand
            log.info("scaled default CPUs per worker by %.2f to fit %.0f CPUs", scale, cluster_cpus)
            operators = [
                op if op.options.num_cpus is not None else replace(op, num_cpus=op.num_cpus * scale) for op in operators
            ]
        return operators

    @staticmethod
    def _pool_size(op: Operator, cluster_cpus: float, videos: int | None) -> int:
        if op.options.concurrency is not None:
            return op.options.concurrency
        if not op.actor or op.num_gpus > 0 or op.num_cpus <= 0:
            return 1
        room = max(1, int(cluster_cpus // op.num_cpus))
        return max(1, min(room, videos)) if videos is not None else room

    def video_outcomes(self, runner: StageRunner, videos: list[VideoItem]) -> Iterable[list[Outcome]]:
        import ray.data
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        if not videos:  # all cached: no Ray at all
            return
        self._init_ray()
        context = ray.data.DataContext.get_current()
        context.enable_progress_bars = False
        context.print_on_execution_start = False
        logging.getLogger("ray.data").setLevel(logging.WARNING)
        # Its "progress bars disabled" notice: this executor shows its own progress.
        logging.getLogger("ray.data._internal.progress").setLevel(logging.ERROR)
        rows = [
            {"video_id": v.video_id, "video": json.dumps(asdict(v)), "keys": "{}", "outcomes": "[]"} for v in videos
        ]
        dataset: ray.data.Dataset = ray.data.from_items(rows, override_num_blocks=len(rows))
        if runner.progress is not None and self._progress_actor is None:  # one for the run's batches
            # On the driver's own node: a worker node that dies must not take the run's progress with it.
            here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
            self._progress_actor = ray.remote(num_cpus=0)(ProgressActor).options(scheduling_strategy=here).remote()
        actor = self._progress_actor
        for op in self.operators(float(ray.cluster_resources().get("CPU", 1.0)), len(videos)):
            args = (self.plan.config, op.stages, self.force, actor)
            if op.actor:
                dataset = dataset.map_batches(
                    StageActor,
                    fn_constructor_args=args,
                    batch_size=op.options.batch_size,
                    batch_format="default",
                    compute=ray.data.ActorPoolStrategy(size=op.size),
                    num_cpus=op.num_cpus,
                    num_gpus=op.num_gpus or None,
                )
            else:
                compute = ray.data.TaskPoolStrategy(size=op.options.concurrency) if op.options.concurrency else None
                dataset = dataset.map(_run_task, fn_args=args, num_cpus=op.num_cpus, compute=compute)  # type: ignore[arg-type]  # Ray's stub omits fn_args
        with _forwarding(actor, runner.progress):
            for row in dataset.iter_rows():
                yield [Outcome(**o) for o in json.loads(row["outcomes"])]


@contextmanager
def _forwarding(actor: Any, sink: ProgressSink | None, period_s: float = 0.25) -> Iterator[None]:
    """While the pipeline streams, hand the workers' progress events to ``sink`` every ``period_s``
    (from a thread: the driver is blocked on the rows), and the last ones when it ends."""
    import ray

    if actor is None or sink is None:
        yield
        return
    stop = threading.Event()

    def forward() -> None:
        try:
            events = ray.get(actor.drain.remote())
        except Exception as exc:  # noqa: BLE001  (progress must never fail a run; the rows say how it went)
            log.debug("progress events could not be read: %s", exc)
            return
        for event in events:
            sink(ProgressEvent(**event))

    def loop() -> None:
        while not stop.wait(period_s):
            forward()

    thread = threading.Thread(target=loop, name="compose-progress", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        forward()
        ray.kill(actor)
