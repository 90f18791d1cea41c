"""Every path in the artifact store comes from the templates in this module.

Store layout (``<root>`` is the ``store`` URI of the config)::

    <root>/<stage>/<video_id>/<key>/<artifact files>   per-video stage output
    <root>/<stage>/<video_id>/<key>/_COMPLETE.json      completion record, written last
    <root>/<stage>/<video_id>/<key>/_FAILED.json        failure record (code, message, attempts)
    <root>/<stage>/_corpus/<key>/...                    corpus-level stage output, same records
    <root>/<stage>/_index/<video_id>~<key>~done[~<verdict>]   the state index (``pipeline.index``):
    <root>/<stage>/_index/<video_id>~<key>~failed             empty markers, one listing per stage
    <root>/_runs/<run_id>/config.json                   the resolved config of one run
    <root>/_runs/<run_id>/summary.json                  that run's per-stage counters and timings

Names depend only on stage, video id and cache key, never on worker count or listing order.
Video ids cannot start with ``_``, so ``_corpus``, ``_index`` and ``_runs`` never collide with a video.
"""

from __future__ import annotations

COMPLETE_RECORD = "_COMPLETE.json"
FAILED_RECORD = "_FAILED.json"
CORPUS_SCOPE_DIR = "_corpus"
INDEX_DIR = "_index"
RUNS_DIR = "_runs"


def join(*parts: str) -> str:
    """Join store path components with ``/`` (pyarrow.fs paths are always ``/``-separated)."""
    return "/".join(p.strip("/") if i else p.rstrip("/") for i, p in enumerate(parts) if p != "")


def artifact_dir(root: str, stage: str, video_id: str, key: str) -> str:
    return join(root, stage, video_id, key)


def corpus_artifact_dir(root: str, stage: str, key: str) -> str:
    return join(root, stage, CORPUS_SCOPE_DIR, key)


def index_dir(root: str, stage: str) -> str:
    return join(root, stage, INDEX_DIR)


def run_dir(root: str, run_id: str) -> str:
    return join(root, RUNS_DIR, run_id)
