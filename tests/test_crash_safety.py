"""A failure or a kill in the middle of writing a stage output leaves no completion record,
and the next run redoes that video only."""

from __future__ import annotations

import glob
import json
import os

from pipeline import layout
from pipeline.config import load_config
from pipeline.executor import InProcessExecutor
from pipeline.status import collect_status

from conftest import run_cli, write_config
from helpers.plugin_stages import read_calls

STAGES = {"decode": {}, "tally": {}, "tally_summary": {}}


def _tally_dirs(store, video_id):
    return [p for p in glob.glob(os.path.join(store, "tally", video_id, "*")) if os.path.isdir(p)]


def test_exception_mid_write_fails_that_video_only(tmp_path, small_corpus, calls_dir, monkeypatch):
    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    monkeypatch.setenv("COMPOSE_TEST_CRASH", "raise:clip1")
    summary = InProcessExecutor(load_config(str(config)), progress=False).run()
    assert summary.stages["tally"].done == 2 and summary.stages["tally"].failed == 1
    [failure] = summary.failures
    assert (failure.stage, failure.video_id, failure.code) == ("tally", "clip1", "error")
    assert "injected failure for clip1" in failure.message
    [slot_dir] = _tally_dirs(tmp_path / "store", "clip1")
    assert sorted(os.listdir(slot_dir)) == [layout.FAILED_RECORD], "partial outputs are removed, no completion record"

    report = collect_status(load_config(str(config)))
    assert (report.stages["tally"].done, report.stages["tally"].failed) == (2, 1)
    assert "injected failure" in report.render()

    monkeypatch.delenv("COMPOSE_TEST_CRASH")
    (calls_dir / "calls.log").unlink()
    rerun = InProcessExecutor(load_config(str(config)), progress=False).run()
    assert read_calls(calls_dir) == [("tally", "clip1"), ("tally_summary", "_corpus")]
    assert rerun.stages["decode"].cached == 3 and not rerun.failures
    assert sorted(os.listdir(slot_dir)) == sorted([layout.COMPLETE_RECORD, "part1.parquet", "part2.parquet"])


def test_kill_mid_write_leaves_no_record_and_resumes(tmp_path, small_corpus, calls_dir):
    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    killed = run_cli("run", str(config), "--no-progress", env={"COMPOSE_TEST_CRASH": "kill:clip1"})
    assert killed.returncode == -9, killed.stderr
    assert read_calls(calls_dir) == [("tally", "clip0"), ("tally", "clip1")]
    [slot_dir] = _tally_dirs(tmp_path / "store", "clip1")
    assert os.listdir(slot_dir) == ["part1.parquet"], "the half-written output has no completion record"
    with open(slot_dir + ".attempts.json") as f:
        assert json.load(f) == {"died": 1}

    (calls_dir / "calls.log").unlink()
    resumed = run_cli("run", str(config), "--no-progress", check=True)
    assert read_calls(calls_dir) == [("tally", "clip1"), ("tally", "clip2"), ("tally_summary", "_corpus")]
    assert "FAILED" not in resumed.stdout
    status = run_cli("status", str(config), check=True).stdout
    assert "tally              3       0        0" in status


def test_a_video_that_keeps_killing_the_process_is_quarantined(tmp_path, small_corpus, calls_dir):
    stages = {"decode": {}, "tally": {}}
    config = write_config(
        tmp_path / "run.yaml", small_corpus, stages, plugins=["helpers.plugin_stages"], executor={"quarantine_after": 2}
    )
    for _ in range(2):
        assert run_cli("run", str(config), "--no-progress", env={"COMPOSE_TEST_CRASH": "kill:clip1"}).returncode == -9
    third = run_cli("run", str(config), "--no-progress", env={"COMPOSE_TEST_CRASH": "kill:clip1"})
    assert third.returncode == 1, third.stderr
    assert "FAILED tally clip1 [quarantined]: quarantined after 2 attempts" in third.stdout
    status = run_cli("status", str(config), check=True).stdout
    assert "tally              2       1        0" in status and "[quarantined]" in status
    again = run_cli("run", str(config), "--no-progress")
    assert "[quarantined]" in again.stdout, "quarantine holds until forced"
    forced = run_cli("run", str(config), "--no-progress", "--stage", "tally", "--force", check=True)
    assert "FAILED" not in forced.stdout


def test_interrupting_a_healthy_video_never_quarantines_it(tmp_path, small_corpus, calls_dir):
    """Three Ctrl-C while a video is being processed: it is retried afterwards as if nothing happened."""
    import signal
    import subprocess
    import sys
    import time

    from conftest import TESTS_DIR

    stages = {"decode": {}, "tally": {}}
    config = write_config(
        tmp_path / "run.yaml", small_corpus, stages, plugins=["helpers.plugin_stages"], executor={"quarantine_after": 2}
    )
    compose = os.path.join(os.path.dirname(sys.executable), "compose")
    env = {
        **os.environ,
        "PYTHONPATH": str(TESTS_DIR),
        "COMPOSE_TEST_CRASH": "hang:clip1",
        "COMPOSE_TEST_CALLS": str(calls_dir),
    }

    def hung(attempt: int) -> bool:
        parts = glob.glob(os.path.join(tmp_path, "store", "tally", "clip1", "*", "part1.parquet"))
        return read_calls(calls_dir).count(("tally", "clip1")) > attempt and bool(parts)

    for attempt in range(3):
        # A shell without job control starts background commands with SIGINT ignored, and Python keeps an
        # ignored SIGINT ignored: restore the default so the child reacts to Ctrl-C as in a terminal.
        child = subprocess.Popen(
            [compose, "run", str(config), "--no-progress"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        # Interrupt inside the hang: this attempt's call recorded and its first file written (each attempt clears
        # the slot before the call), not while the stage may still be in pyarrow's write of that file.
        deadline = time.monotonic() + 60
        while not hung(attempt) and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.3)
        child.send_signal(signal.SIGINT)
        assert child.wait(timeout=60) != 0
    [slot_dir] = _tally_dirs(tmp_path / "store", "clip1")
    assert not os.path.exists(slot_dir + ".attempts.json"), "an interrupt is not an attempt that died"
    finished = run_cli("run", str(config), "--no-progress", check=True)
    assert "quarantined" not in finished.stdout
    assert "tally              3       0        0" in run_cli("status", str(config), check=True).stdout


def test_a_model_that_cannot_be_loaded_is_tried_once_per_worker_not_once_per_video(tmp_path, small_corpus, calls_dir):
    config = write_config(
        tmp_path / "run.yaml", small_corpus, {"decode": {}, "unloadable": {}}, plugins=["helpers.plugin_stages"]
    )
    summary = InProcessExecutor(load_config(str(config)), progress=False).run()
    assert read_calls(calls_dir) == [("unloadable", "setup")]
    assert [(f.video_id, f.code) for f in summary.failures] == [
        (v, "no_checkpoint") for v in ("clip0", "clip1", "clip2")
    ]
    assert all("stages.unloadable.model" in f.message for f in summary.failures)
