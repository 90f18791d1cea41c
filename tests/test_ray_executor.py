"""The Ray executor: same artifacts as in-process, per-video errors, worker kills, quarantine, driver kills."""

from __future__ import annotations

import filecmp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.config import load_config
from pipeline.executor import InProcessExecutor
from pipeline.ray_executor import RayExecutor
from workers.synth import SynthSpec, write_corpus

from conftest import TESTS_DIR, run_cli, write_config
from helpers.plugin_stages import read_calls

pytestmark = [pytest.mark.ray]

SYNTHETIC = {"backend": {"name": "synthetic"}}
ALL_STAGES = {
    "decode": {},
    "mask": SYNTHETIC,
    "pointmap": {"max_points": 300, **SYNTHETIC},
    "hands": SYNTHETIC,
    "catalog": {},
    "compose": {},
    "anchor": {"every": 4},
    "feasibility": {"time_scale": 4.0, "grasp_spins": 4, "grasp_tilts_deg": [0.0]},
}
TALLY_STAGES = {"decode": {}, "tally": {}, "tally_summary": {}}


@pytest.fixture(scope="module")
def ray_session():
    import ray

    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(TESTS_DIR), os.environ.get("PYTHONPATH")]))
    for attempt in range(3):  # as `compose run` does: Ray's fixed 30 s node wait can pass on a busy 2-core machine
        try:
            ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING")
            break
        except Exception:
            ray.shutdown()
            if attempt == 2:
                raise
            time.sleep(2.0 * (attempt + 1))
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def synth_corpus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth_ray")
    write_corpus(str(out), SynthSpec(videos=3, seed=2, frames=10, width=64, height=48))
    return out


def artifact_files(store: Path) -> list[str]:
    return sorted(str(p.relative_to(store)) for p in store.rglob("*") if p.is_file() and "_runs" not in p.parts)


def test_same_artifacts_byte_for_byte_as_in_process(ray_session, synth_corpus, tmp_path):
    """Perception, ComPose, anchoring and the robot check (torch, BLAS and MuJoCo in Ray workers), and the same
    progress events from inside each video (every one, with no throttling)."""
    manifest = synth_corpus / "manifest.csv"
    every_event = {"progress_interval_s": 0}
    inprocess = write_config(tmp_path / "a.yaml", manifest, ALL_STAGES, store=tmp_path / "a", executor=every_event)
    on_ray = write_config(
        tmp_path / "b.yaml", manifest, ALL_STAGES, store=tmp_path / "b", executor={"kind": "ray", **every_event}
    )
    events: dict[str, list] = {"inprocess": [], "ray": []}
    first = InProcessExecutor(load_config(str(inprocess)), progress=False, on_progress=events["inprocess"].append).run()
    second = RayExecutor(load_config(str(on_ray)), progress=False, on_progress=events["ray"].append).run()
    assert not first.failures and not second.failures
    seen = {name: {(e.stage, e.video_id, e.done, e.total, e.unit) for e in got} for name, got in events.items()}
    decode = sorted(e for e in seen["inprocess"] if e[0] == "decode" and e[1] == "synth_002_000")
    assert decode == [("decode", "synth_002_000", k, 10, "frames") for k in range(1, 11)]
    assert seen["ray"] == seen["inprocess"]
    assert second.stages["feasibility"].done == 3 and second.stages["catalog"].done == 1
    files = artifact_files(tmp_path / "a")
    assert files == artifact_files(tmp_path / "b") and len(files) > 20
    mismatched = [f for f in files if not filecmp.cmp(tmp_path / "a" / f, tmp_path / "b" / f, shallow=False)]
    assert mismatched == []
    cached = RayExecutor(load_config(str(on_ray)), progress=False)
    cached._init_ray = lambda: pytest.fail("a fully cached run is decided in the driver, with no Ray work")  # type: ignore[method-assign]
    assert cached.run().all_cached


def tally_stages(calls_dir, crash: str) -> dict:
    return {"decode": {}, "tally": {"calls_dir": str(calls_dir), "crash": crash}, "tally_summary": {}}


def ray_tally_config(tmp_path, corpus, calls_dir, crash: str, **executor):
    """A Ray run of the tally stages over ``corpus`` whose ``crash`` says which videos fail how."""
    stages = tally_stages(calls_dir, crash)
    config = write_config(
        tmp_path / "run.yaml", corpus, stages, plugins=["helpers.plugin_stages"], executor={"kind": "ray", **executor}
    )
    return load_config(str(config))


def test_a_backend_declared_on_cuda_gets_gpu_workers_of_its_own(synth_corpus, tmp_path):
    stages = {
        "decode": {},
        "mask": {"backend": {"name": "sam3", "device": "cuda"}},
        "pointmap": {"backend": {"name": "synthetic"}},
        "hands": {"backend": {"name": "synthetic"}},
    }
    config = write_config(tmp_path / "gpu.yaml", synth_corpus / "manifest.csv", stages)
    operators = {
        stage: op for op in RayExecutor(load_config(str(config)), progress=False).operators(2.0) for stage in op.stages
    }
    assert operators["mask"].stages == ("mask",) and operators["mask"].actor and operators["mask"].num_gpus == 1.0
    assert operators["pointmap"].num_gpus == 0.0 and operators["decode"].num_gpus == 0.0


def test_model_stages_get_an_actor_per_cpu_the_cluster_has_room_for(synth_corpus, tmp_path):
    stages = {"decode": {}, "mask": SYNTHETIC, "pointmap": SYNTHETIC, "hands": SYNTHETIC}
    config = write_config(tmp_path / "cpu.yaml", synth_corpus / "manifest.csv", stages)
    executor = RayExecutor(load_config(str(config)), progress=False)
    decode, models = executor.operators(8.0, videos=3)
    assert models.stages == ("hands", "mask", "pointmap") and models.actor
    assert (models.size, decode.size) == (3, 1), "one actor per video while the cluster has room"
    decode, models = executor.operators(2.0, videos=10)
    assert models.size == 2 and models.num_cpus * 2 + decode.num_cpus <= 2.0, "scaled to fit beside decode"
    pinned = write_config(
        tmp_path / "pinned.yaml",
        synth_corpus / "manifest.csv",
        stages,
        executor={"stages": {"mask": {"concurrency": 1}}},
    )
    sizes = {op.stages: op.size for op in RayExecutor(load_config(str(pinned)), progress=False).operators(8.0, 3)}
    assert sizes[("mask",)] == 1 and sizes[("hands",)] == sizes[("pointmap",)] == 3


def test_errors_travel_in_rows_and_a_killed_worker_is_retried(ray_session, small_corpus, calls_dir, tmp_path):
    config = ray_tally_config(tmp_path, small_corpus, calls_dir, "raise:clip0,kill_once:clip1")
    summary = RayExecutor(config, progress=False).run()
    assert summary.stages["tally"].done == 2 and summary.stages["tally"].failed == 1
    assert [(f.video_id, f.code) for f in summary.failures] == [("clip0", "error")]
    calls = [v for s, v in read_calls(calls_dir) if s == "tally"]
    assert sorted(calls) == ["clip0", "clip1", "clip1", "clip2"], "clip1's worker died once and was retried"
    finished = sorted(p.parts[-3] for p in (tmp_path / "store" / "tally").rglob("_COMPLETE.json"))
    assert finished == ["clip1", "clip2"], "every video done exactly once"
    assert not list((tmp_path / "store" / "tally").rglob("*.tmp-*")), "no partial artifact is visible"


def test_a_corpus_walked_in_buckets_goes_to_ray_a_batch_at_a_time(
    ray_session, small_corpus, calls_dir, tmp_path, monkeypatch
):
    monkeypatch.setattr("pipeline.groups.GROUP_VIDEOS", 2)  # three videos: hash buckets
    monkeypatch.setattr(RayExecutor, "run_batch", 2)  # and two Ray Data pipelines
    config = ray_tally_config(tmp_path, small_corpus, calls_dir, "")
    summary = RayExecutor(config, progress=True).run()
    assert [summary.stages[n].done for n in ("decode", "tally", "tally_summary")] == [3, 3, 1]
    assert sorted(v for s, v in read_calls(calls_dir) if s == "tally") == ["clip0", "clip1", "clip2"]
    rerun = RayExecutor(config, progress=False).run()
    assert rerun.all_cached


def test_a_poison_video_is_quarantined_and_the_rest_completes(ray_session, small_corpus, calls_dir, tmp_path):
    config = ray_tally_config(tmp_path, small_corpus, calls_dir, "kill:clip2", quarantine_after=2)
    summary = RayExecutor(config, progress=False).run()
    assert summary.stages["tally"].done == 2
    [failure] = summary.failures
    assert (failure.video_id, failure.code) == ("clip2", "quarantined")
    assert "2 attempts that ended with their worker process" in failure.message
    assert summary.stages["tally_summary"].done == 1, "the corpus stage runs over the videos that finished"


def start_a_driver_that_finishes_two_videos_of_three(small_corpus, tmp_path, **popen) -> tuple[Path, subprocess.Popen]:
    """``compose run`` on Ray (its own process group) over three clips whose third hangs in ``tally``; returns
    once the other two have finished it."""
    config = write_config(
        tmp_path / "run.yaml",
        small_corpus,
        TALLY_STAGES,
        plugins=["helpers.plugin_stages"],
        executor={"kind": "ray", "num_cpus": 2, "stages": {"tally": {"concurrency": 1}}},
    )
    env = {**os.environ, "PYTHONPATH": str(TESTS_DIR), "COMPOSE_TEST_CRASH": "hang:clip2"}
    compose = os.path.join(os.path.dirname(sys.executable), "compose")
    driver = subprocess.Popen([compose, "run", str(config), "--no-progress"], env=env, start_new_session=True, **popen)
    store = tmp_path / "store" / "tally"
    deadline = time.time() + 240  # a Ray instance of its own, started beside the session's on a loaded 2-core machine
    while time.time() < deadline and len(list(store.rglob("_COMPLETE.json"))) < 2 and driver.poll() is None:
        time.sleep(0.5)
    finished = len(list(store.rglob("_COMPLETE.json")))
    if finished != 2:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
        out, err = driver.communicate(timeout=60)
        raise AssertionError(f"the driver finished {finished} of 2 videos (exit {driver.returncode}):\n{out}\n{err}")
    return config, driver


def wait_for_the_session_to_end(driver: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until no process of the driver's session (its Ray instance: workers, raylet, GCS) runs any more: a user who
    reads the error and types the command again gives it those seconds too."""
    import psutil

    deadline = time.time() + timeout
    while time.time() < deadline:
        running = []
        for process in psutil.process_iter():
            try:
                if os.getsid(process.pid) == driver.pid and process.status() != psutil.STATUS_ZOMBIE:
                    running.append(process.pid)
            except (OSError, psutil.Error):  # gone meanwhile
                pass
        if not running:
            return
        time.sleep(0.5)
    raise AssertionError(f"processes {running} of the ended driver's session still run after {timeout:.0f} s")


def assert_the_rerun_computes_only_the_unfinished_video(config: Path, calls_dir: Path) -> None:
    (calls_dir / "calls.log").unlink()
    resumed = run_cli("run", str(config), "--no-progress", check=True)
    assert "FAILED" not in resumed.stdout
    # Ray may run it twice: a worker of the new instance died once in CI ("connection error", while the killed
    # instance was still being torn down) and Ray retried the task.
    assert {v for s, v in read_calls(calls_dir) if s == "tally"} == {"clip2"}, "finished videos are not recomputed"


def test_killed_driver_resumes_without_recomputing(small_corpus, calls_dir, tmp_path):
    config, driver = start_a_driver_that_finishes_two_videos_of_three(
        small_corpus, tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    os.killpg(driver.pid, signal.SIGKILL)
    driver.wait()
    wait_for_the_session_to_end(driver)
    assert_the_rerun_computes_only_the_unfinished_video(config, calls_dir)


def test_a_driver_that_ray_ends_says_so_and_what_finished_and_the_rerun_resumes(small_corpus, calls_dir, tmp_path):
    """Killing the node's dashboard agent takes its raylet down, and Ray then ends the driver process without a
    Python exception: the supervising ``compose run`` still says what happened and where the store stands."""
    import psutil

    config, driver = start_a_driver_that_finishes_two_videos_of_three(
        small_corpus, tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    agents = [
        p for p in psutil.Process(driver.pid).children(recursive=True) if "dashboard/agent.py" in " ".join(p.cmdline())
    ]
    assert len(agents) == 1
    agents[0].kill()
    out, err = driver.communicate(timeout=120)
    assert driver.returncode == 1
    assert "error: the Ray driver ended abruptly" in err
    assert f"run `compose run {config}` again to resume" in err
    tally = next(line for line in out.splitlines() if line.startswith("tally "))
    assert tally.split()[1:] == ["2", "0", "1"], out  # done, failed, pending
    wait_for_the_session_to_end(driver)
    assert_the_rerun_computes_only_the_unfinished_video(config, calls_dir)


def test_a_local_ray_instance_that_cannot_start_is_tried_again_then_reported_and_the_store_is_untouched(
    small_corpus, calls_dir, tmp_path
):
    """Ray's temporary directory a file: every start of a local instance fails at once, in a fresh driver each time."""
    config = write_config(
        tmp_path / "run.yaml", small_corpus, TALLY_STAGES, plugins=["helpers.plugin_stages"], executor={"kind": "ray"}
    )
    (tmp_path / "not_a_dir").write_text("")
    result = run_cli("run", str(config), "--no-progress", env={"RAY_TMPDIR": str(tmp_path / "not_a_dir")})
    assert result.returncode == 1, result.stderr
    assert "starting it again (try 2 of 3)" in result.stderr and "(try 3 of 3)" in result.stderr
    assert "error: could not start a local Ray instance: NotADirectoryError" in result.stderr
    assert "(3 tries). Nothing ran and the store is as it was; wait until the machine is less busy" in result.stderr
    assert f"run `compose run {config}` again" in result.stderr
    assert not (calls_dir / "calls.log").exists()
    assert not list((tmp_path / "store").rglob("_COMPLETE.json"))


def test_a_cluster_that_cannot_be_reached_is_reported_and_address_local_runs_here_instead(
    small_corpus, calls_dir, tmp_path
):
    """The config names a cluster where nothing listens: the run says it could not reach it (one try: a cluster
    is not started here) and computes nothing; ``--address local`` is the user's word over the config."""
    config = write_config(
        tmp_path / "run.yaml",
        small_corpus,
        TALLY_STAGES,
        plugins=["helpers.plugin_stages"],
        executor={"kind": "ray", "num_cpus": 2, "address": "ray://127.0.0.1:1"},
    )
    unreachable = run_cli("run", str(config), "--no-progress", env={"RAY_CLIENT_INITIAL_CONNECTION_TIMEOUT_S": "1"})
    assert unreachable.returncode == 1, unreachable.stderr
    assert "error: could not reach the Ray cluster at ray://127.0.0.1:1: ConnectionError" in unreachable.stderr
    assert "starting it again" not in unreachable.stderr and "tries)" not in unreachable.stderr
    assert "check that the cluster at ray://127.0.0.1:1 is up" in unreachable.stderr
    assert not (calls_dir / "calls.log").exists()
    assert not list((tmp_path / "store").rglob("_COMPLETE.json"))
    result = run_cli("run", str(config), "--address", "local", "--no-progress", check=True)
    assert "3 videos" in result.stdout
    assert sorted(v for s, v in read_calls(calls_dir) if s == "tally") == ["clip0", "clip1", "clip2"]
