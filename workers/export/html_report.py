"""The static HTML run report: ``index.html`` plus the per-video PNGs of the report stage, in a folder.

Per run: a status table (per stage done / pending / failed, and each failure's message) and per-stage
timings (seconds per video and frames per second from the latest run in which each stage did work).
Per video: the feasibility verdict with its reasons, error numbers when the corpus has ground truth,
and the trajectory, alpha and joint-weight figures.
"""

from __future__ import annotations

import html
import json
import os
from dataclasses import dataclass
from typing import Any

from pipeline.summary import StatusReport, describe_verdicts
from workers.formats import VideoReport

FIGURES = ("trajectory.png", "alpha.png", "weights.png")


@dataclass
class VideoSection:
    video_id: str
    info: VideoReport
    figures: dict[str, bytes]
    """PNG bytes by file name (``FIGURES``)."""


STYLE = """body{font-family:system-ui,sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;margin:1em 0}
td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}th{background:#f3f3f3}td.l,th.l{text-align:left}
.pass{color:#0a7a2f;font-weight:600}.fail{color:#b3261e;font-weight:600}img{max-width:100%;display:block;margin:.5em 0}
section{border-top:1px solid #ddd;margin-top:2em;padding-top:1em}"""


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


def write_report(
    folder: str,
    config_path: str,
    store_uri: str,
    status: StatusReport,
    summaries: list[dict[str, Any]],
    videos: list[VideoSection],
) -> str:
    """Write ``index.html`` and the figures into ``folder`` (which exists); returns the page's path."""
    timings = _latest_timings(summaries)
    latest = summaries[-1].get("stages", {}) if summaries else {}
    rows = []
    for name, counts in status.stages.items():
        t = timings.get(name, {})
        per = f"{t['seconds'] / t['done']:.2f}" if t.get("done") else ""
        fps = f"{t['frames'] / t['seconds']:.1f}" if t.get("seconds") and t.get("frames") else ""
        last = latest.get(name, {})
        outcome = describe_verdicts(status.verdicts[name]) if name in status.verdicts else ""
        rows.append(
            f"<tr><td class=l>{_e(name)}</td><td>{counts.done}</td><td>{counts.pending}</td><td>{counts.failed}</td>"
            + "".join(f"<td>{last.get(k, '')}</td>" for k in ("done", "cached", "failed", "blocked"))
            + f"<td>{per}</td><td>{fps}</td><td class=l>{_e(outcome)}</td></tr>"
        )
    failures = "".join(
        f"<tr><td class=l>{_e(f.stage)}</td><td class=l>{_e(f.video_id or '')}</td><td class=l>{_e(f.code)}</td>"
        f"<td class=l>{_e(f.message)}</td></tr>"
        for f in status.failures
    )
    if status.failures_total > len(status.failures):
        more = status.failures_total - len(status.failures)
        failures += (
            f"<tr><td class=l colspan=4>... and {more} more (<code>compose status --all-failures</code>)</td></tr>"
        )
    sections = []
    for video in sorted(videos, key=lambda v: v.video_id):
        video_id, info = video.video_id, video.info
        os.makedirs(os.path.join(folder, "videos", video_id))
        for name in FIGURES:
            with open(os.path.join(folder, "videos", video_id, name), "wb") as f:
                f.write(video.figures[name])
        verdict = "<span class=pass>feasible</span>" if info.passed else "<span class=fail>not feasible</span>"
        reasons = "".join(f"<li>{_e(r)}</li>" for r in info.reasons)
        errors = ", ".join(
            f"{k} {v:.3g}" for k, v in (("ARE_deg", info.ARE_deg), ("ATE_m", info.ATE_m)) if v is not None
        )
        confidence = (
            f"; pose confident on {info.confident_share:.0%} of frames (longest run {info.longest_confident_frames}"
            + (f"; elsewhere mostly {_e(info.doubtful_cue)}" if info.doubtful_cue else "")
            + ")"
            if info.confident_share is not None
            else ""
        )
        camera = {True: "; camera motion taken out", False: "; camera taken as still", None: ""}[info.camera_moving]
        sections.append(
            f"<section id='{_e(video_id)}'><h2>{_e(video_id)}</h2><p>{info.frames} frames{camera}; robot: {verdict}"
            f"{'; ' + _e(errors) + ' against ground truth' if errors else ''}; mean alpha {info.mean_alpha or 0:.2f}"
            f"{confidence}</p>"
            f"{'<ul>' + reasons + '</ul>' if reasons else ''}"
            + "".join(f"<img src='videos/{_e(video_id)}/{n}' alt='{n[:-4]} of {_e(video_id)}'>" for n in FIGURES)
            + "</section>"
        )
    page = f"""<!doctype html><html><head><meta charset=utf-8><title>compose report</title><style>{STYLE}</style></head><body>
<h1>compose run report</h1><p>config {_e(config_path)}; {status.videos} videos; store {_e(store_uri)}</p>
<h2>Status and timings</h2><p>Now: per stage, videos finished, pending and failed for the config as it is. Latest run
({_e(summaries[-1].get("run_id", "")) if summaries else "none"}): what it computed, reused from the cache, failed and could not run
because an upstream stage failed. Timings: the latest run in which the stage computed something.</p>
<table><tr><th class=l>stage</th><th>done</th><th>pending</th><th>failed</th><th>run: done</th><th>run: cached</th><th>run: failed</th>
<th>run: blocked</th><th>s / video</th><th>frames / s</th><th class=l>outcome</th></tr>
{"".join(rows)}</table>
{"<h2>Failures</h2><table><tr><th class=l>stage</th><th class=l>video</th><th class=l>code</th><th class=l>message</th></tr>" + failures + "</table>" if failures else ""}
<h2>Videos</h2>{"".join(sections) or "<p>No video has finished the report stage.</p>"}
<script type=application/json id=summary>{json.dumps({"videos": sorted(v.video_id for v in videos)})}</script></body></html>"""
    page_path = os.path.join(folder, "index.html")
    with open(page_path, "w") as f:
        f.write(page)
    return page_path
