"""Publishing on local disk in two phases, and ``compose export``: every export goes through here.

A folder is built in a staging folder beside its target and then swapped into place, so readers see
the old folder or the new one, never half of either. The swap is two renames (target to a parked
``.old`` name, staging to target); a process killed between them leaves the target missing and the
parked copy beside it, which ``recover`` (run before every export) puts back. Leftover staging
folders of killed exports are removed by the same call.

``export`` runs a stage (adding it to the config when absent) and what it needs, then hands the
stage's finished outputs and a staging folder to ``Stage.publish``, which writes and validates the
result; only then is it committed.
"""

from __future__ import annotations

import glob
import logging
import os
import shutil
import uuid
from dataclasses import dataclass
from typing import Any

from pipeline import layout
from pipeline.config import LoadedConfig, with_stage
from pipeline.stage import PublishContext, PublishError
from pipeline.store import redact_uri
from pipeline.summary import RunSummary

log = logging.getLogger("compose")


def staging_dir(target: str) -> str:
    """A new, empty folder beside ``target`` (same file system, so the final rename is atomic)."""
    target = os.path.abspath(target)
    parent = os.path.dirname(target)
    os.makedirs(parent, exist_ok=True)
    path = os.path.join(parent, f".{os.path.basename(target)}.partial-{uuid.uuid4().hex[:8]}")
    os.makedirs(path)
    return path


def _parked(target: str) -> list[str]:
    parent, base = os.path.split(os.path.abspath(target))
    return sorted(glob.glob(os.path.join(parent, f".{glob.escape(base)}.old-*")), key=os.path.getmtime)


def recover(target: str) -> None:
    """Finish what a killed publish left: put a parked target back if the target is missing, and
    remove parked copies and staging folders once the target stands."""
    target = os.path.abspath(target)
    parked = _parked(target)
    if parked and not os.path.exists(target):
        os.replace(parked.pop(), target)
        log.warning("restored %s from an interrupted publish", target)
    parent, base = os.path.split(target)
    for leftover in parked + glob.glob(os.path.join(parent, f".{glob.escape(base)}.partial-*")):
        shutil.rmtree(leftover, ignore_errors=True)


def swap_into_place(staging: str, target: str) -> None:
    """Replace ``target`` (if any) by ``staging``; recoverable at every point (see ``recover``)."""
    target = os.path.abspath(target)
    if not os.path.exists(target):
        os.replace(staging, target)
        return
    parent, base = os.path.split(target)
    old = os.path.join(parent, f".{base}.old-{uuid.uuid4().hex[:8]}")
    os.replace(target, old)
    os.replace(staging, target)
    shutil.rmtree(old, ignore_errors=True)


@dataclass
class ExportResult:
    out: str
    lines: list[str]
    summary: RunSummary


def run_summaries(config: LoadedConfig) -> list[dict[str, Any]]:
    """Every run's summary in the config's store, oldest first."""
    import pyarrow.fs as pafs

    from pipeline.store import Store

    store = Store(config.run.store)
    runs_dir = layout.join(store.root, layout.RUNS_DIR)
    if not store.exists(runs_dir):
        return []
    runs = sorted(
        info.path
        for info in store.fs.get_file_info(pafs.FileSelector(runs_dir))
        if info.type == pafs.FileType.Directory
    )
    return [s for s in (store.read_json(layout.join(run, "summary.json")) for run in runs) if s]


def export(
    config: LoadedConfig,
    stage: str,
    out: str,
    overwrite: bool = False,
    overrides: dict[str, Any] | None = None,
    progress: bool | None = None,
) -> ExportResult:
    """Run ``stage`` (cached), then publish its finished outputs at ``out`` through ``Stage.publish``.

    Raises ``PublishError`` (nothing published) when ``out`` exists without ``overwrite``, when the
    stage cannot be exported, or when its ``publish`` refuses or its result fails validation.
    """
    from pipeline.launch import make_executor
    from pipeline.registry import get
    from pipeline.stage import can_publish
    from pipeline.status import collect_status, finished_artifacts

    if not can_publish(get(stage)):
        raise PublishError(f"stage {stage!r} has nothing to export; see `compose stages` for the stages that do")
    out = os.path.abspath(out)
    recover(out)
    if os.path.exists(out) and not overwrite:
        raise PublishError(f"{out} exists; pass --overwrite to replace it")
    loaded = with_stage(config, stage, overrides)
    summary = make_executor(loaded, progress=progress, only={stage}).run()
    spec = next(s for s in loaded.stages if s.name == stage)
    finished = finished_artifacts(loaded, stage)
    if not finished:
        raise PublishError(f"the {stage} stage did not finish for any video; see `compose status {loaded.path}`")
    staging = staging_dir(out)
    try:
        ctx = PublishContext(
            staging=staging,
            config_path=loaded.path,
            store_uri=redact_uri(loaded.run.store),
            videos={} if spec.cls.scope == "corpus" else finished,
            corpus=finished.get(layout.CORPUS_SCOPE_DIR),
            status=collect_status(loaded),
            runs=run_summaries(loaded),
        )
        lines = spec.build().publish(ctx)
        swap_into_place(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return ExportResult(out=out, lines=lines, summary=summary)
