"""Runs that share a store: each slot is computed by one of them, the others wait for it and use it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections import Counter

from pipeline.config import load_config
from pipeline.executor import InProcessExecutor
from pipeline.lease import SUFFIX
from pipeline.plan import Plan

from conftest import TESTS_DIR, write_config
from helpers.plugin_stages import read_calls


def test_two_runs_at_once_compute_every_slot_once_and_both_finish(tmp_path, small_corpus, calls_dir):
    stages = {"decode": {}, "tally": {"sleep_s": 0.5, "calls_dir": str(calls_dir)}, "tally_summary": {}}
    config = write_config(tmp_path / "run.yaml", small_corpus, stages, plugins=["helpers.plugin_stages"])
    compose = os.path.join(os.path.dirname(sys.executable), "compose")
    env = {**os.environ, "PYTHONPATH": str(TESTS_DIR)}
    runs = [
        subprocess.Popen(
            [compose, "run", str(config), "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
        )
        for _ in range(2)
    ]
    for run in runs:
        out, err = (text.decode() for text in run.communicate(timeout=300))
        assert run.returncode == 0 and "FAILED" not in out, out + err
    expected = {("tally", f"clip{k}"): 1 for k in range(3)} | {("tally_summary", "_corpus"): 1}
    assert Counter(read_calls(calls_dir)) == expected, "no slot computed twice"
    summary = InProcessExecutor(load_config(str(config)), progress=False).run()
    assert summary.all_cached and not list((tmp_path / "store").rglob("*" + SUFFIX)), "every lease released"


def test_a_lease_whose_holder_is_gone_or_has_lapsed_is_taken_over(tmp_path, small_corpus):
    config = load_config(str(write_config(tmp_path / "run.yaml", small_corpus, {"decode": {}})))
    plan = Plan(config)
    decode = plan.graph.by_name["decode"]
    dead = subprocess.Popen(["true"])
    dead.wait()
    leases = {
        # another machine's run that stopped renewing its lease: it lapses in 2 s
        plan.videos[0]: {"host": "elsewhere", "pid": 1, "token": "a", "expires": time.time() + 2.0},
        # a process of this host that died (a killed worker Ray retries): taken over at once
        plan.videos[1]: {"host": os.uname().nodename, "pid": dead.pid, "token": "b", "expires": time.time() + 3600},
    }
    for video, record in leases.items():
        path = plan.video_slot(decode, video, {}).path + SUFFIX
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as f:
            json.dump(record, f)
    started = time.monotonic()
    summary = InProcessExecutor(config, progress=False).run()
    waited = time.monotonic() - started
    assert summary.stages["decode"].done == 3 and not summary.failures
    assert 1.5 < waited < 30, "the lapsed lease was waited out, not ignored and not waited on for its whole TTL"
    assert not list((tmp_path / "store").rglob("*" + SUFFIX))
