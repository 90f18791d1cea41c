"""The static HTML run report: ``<out>/index.html`` plus the per-video PNGs of the report stage.

Per run: a status table (per stage done / pending / failed, and each failure's message) and per-stage
timings (seconds per video and frames per second from the latest run in which each stage did work).
Per video: the feasibility verdict with its reasons, error numbers when the corpus has ground truth,
and the trajectory, alpha and joint-weight figures. Written to a staging folder and renamed.
"""

from __future__ import annotations

import html
import json
import os

from pipeline import layout
from pipeline.config import LoadedConfig
from pipeline.publish import staging_dir, swap_into_place

STYLE = """body{font-family:system-ui,sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;margin:1em 0}
td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}th{background:#f3f3f3}td.l,th.l{text-align:left}
.pass{color:#0a7a2f;font-weight:600}.fail{color:#b3261e;font-weight:600}img{max-width:100%;display:block;margin:.5em 0}
section{border-top:1px solid #ddd;margin-top:2em;padding-top:1em}"""


def _run_summaries(config: LoadedConfig) -> list[dict]:
    """Every run's summary in the store, oldest first."""
    from pipeline.store import Store

    store = Store(config.run.store)
    runs_dir = layout.join(store.root, layout.RUNS_DIR)
    if not store.exists(runs_dir):
        return {}
    import pyarrow.fs as pafs

    runs = sorted(info.path for info in store.fs.get_file_info(pafs.FileSelector(runs_dir)) if info.type == pafs.FileType.Directory)
    return [s for s in (store.read_json(layout.join(run, "summary.json")) for run in runs) if s]


def _latest_timings(summaries: list[dict]) -> dict[str, dict]:
    """Per stage, the counters of the most recent run that computed something in it."""
    out: dict[str, dict] = {}
    for summary in reversed(summaries):
        for name, counters in summary.get("stages", {}).items():
            if name not in out and counters.get("done"):
                out[name] = {**counters, "run_id": summary.get("run_id")}
    return out


def _e(value) -> str:
    return html.escape(str(value))


def write_report(config: LoadedConfig, out: str, overwrite: bool = True) -> str:
    from pipeline.status import collect_status, finished_artifacts

    status = collect_status(config)
    summaries = _run_summaries(config)
    timings = _latest_timings(summaries)
    latest = summaries[-1].get("stages", {}) if summaries else {}
    per_video = finished_artifacts(config, "report")
    out = os.path.abspath(out)
    if os.path.exists(out) and not overwrite:
        raise FileExistsError(f"{out} exists")
    staging = staging_dir(out)
    rows = []
    for name, counts in status.stages.items():
        t = timings.get(name, {})
        per = f"{t['seconds'] / t['done']:.2f}" if t.get("done") else ""
        fps = f"{t['frames'] / t['seconds']:.1f}" if t.get("seconds") and t.get("frames") else ""
        last = latest.get(name, {})
        rows.append(f"<tr><td class=l>{_e(name)}</td><td>{counts.done}</td><td>{counts.pending}</td><td>{counts.failed}</td>"
                    + "".join(f"<td>{last.get(k, '')}</td>" for k in ("done", "cached", "failed", "blocked"))
                    + f"<td>{per}</td><td>{fps}</td></tr>")
    failures = "".join(f"<tr><td class=l>{_e(f.stage)}</td><td class=l>{_e(f.video_id or '')}</td><td class=l>{_e(f.code)}</td>"
                       f"<td class=l>{_e(f.message)}</td></tr>" for f in status.failures)
    sections = []
    for video_id, artifacts in sorted(per_video.items()):
        folder = os.path.join(staging, "videos", video_id)
        os.makedirs(folder)
        for name in ("trajectory.png", "alpha.png", "weights.png"):
            with open(os.path.join(folder, name), "wb") as f:
                f.write(artifacts.read_bytes(name))
        info = artifacts.read_json("report.json") or {}
        verdict = ("<span class=pass>feasible</span>" if info.get("passed")
                   else "<span class=fail>not feasible</span>" if info.get("passed") is False else "no verdict")
        reasons = "".join(f"<li>{_e(r)}</li>" for r in info.get("reasons", []))
        errors = ", ".join(f"{k} {info[k]:.3g}" for k in ("ARE_deg", "ATE_m") if k in info)
        sections.append(
            f"<section id='{_e(video_id)}'><h2>{_e(video_id)}</h2><p>{info.get('frames', '?')} frames; robot: {verdict}"
            f"{'; ' + _e(errors) + ' against ground truth' if errors else ''}; mean alpha {info.get('mean_alpha') or 0:.2f}</p>"
            f"{'<ul>' + reasons + '</ul>' if reasons else ''}"
            + "".join(f"<img src='videos/{_e(video_id)}/{n}' alt='{n[:-4]} of {_e(video_id)}'>" for n in ("trajectory.png", "alpha.png", "weights.png"))
            + "</section>")
    page = f"""<!doctype html><html><head><meta charset=utf-8><title>compose report</title><style>{STYLE}</style></head><body>
<h1>compose run report</h1><p>config {_e(config.path)}; {status.videos} videos; store {_e(config.run.store)}</p>
<h2>Status and timings</h2><p>Now: per stage, videos finished, pending and failed for the config as it is. Latest run
({_e(summaries[-1].get("run_id", "")) if summaries else "none"}): what it computed, reused from the cache, failed and could not run
because an upstream stage failed. Timings: the latest run in which the stage computed something.</p>
<table><tr><th class=l>stage</th><th>done</th><th>pending</th><th>failed</th><th>run: done</th><th>run: cached</th><th>run: failed</th>
<th>run: blocked</th><th>s / video</th><th>frames / s</th></tr>
{''.join(rows)}</table>
{'<h2>Failures</h2><table><tr><th class=l>stage</th><th class=l>video</th><th class=l>code</th><th class=l>message</th></tr>' + failures + '</table>' if failures else ''}
<h2>Videos</h2>{''.join(sections) or '<p>No video has finished the report stage.</p>'}
<script type=application/json id=summary>{json.dumps({"videos": sorted(per_video)})}</script></body></html>"""
    with open(os.path.join(staging, "index.html"), "w") as f:
        f.write(page)
    swap_into_place(staging, out)
    return os.path.join(out, "index.html")
