"""A real local Ray cluster: `ray start --head` on 127.0.0.1, `compose submit`, artifacts, `ray stop`; a
second node (another raylet on this machine) killed mid-run with the store on an S3 server on loopback."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import pytest

from conftest import TESTS_DIR, run_cli, write_config, write_manifest
from helpers.plugin_stages import read_calls

pytestmark = [pytest.mark.ray, pytest.mark.slow]

BIN = Path(sys.executable).parent


PORT_FLAGS = (
    "--port",
    "--ray-client-server-port",
    "--dashboard-port",
    "--dashboard-agent-listen-port",
    "--dashboard-agent-grpc-port",
    "--metrics-export-port",
    "--runtime-env-agent-port",
    "--node-manager-port",
    "--object-manager-port",
)


def free_ports(count: int) -> list[int]:
    """``count`` distinct ports free now (all held until returned together)."""
    sockets = []
    try:
        for _ in range(count):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            sockets.append(s)
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


WORKER_PORTS = 200


def worker_range_start(taken: set[int], seed: int) -> int:
    """The first port of a 200-port worker range that holds none of ``taken`` (Ray refuses a component port
    inside the worker range; the components' ports, chosen by the kernel, may fall anywhere). It starts
    between 20000 and 32000, below Linux's default ephemeral range, varied by ``seed`` so that two test
    sessions on one machine rarely share it."""
    low = 20000 + seed % 12000
    while any(low <= port <= low + WORKER_PORTS for port in taken):
        low += WORKER_PORTS + 1
    return low


def start_head(env: dict, temp_dir: str) -> dict[str, int]:
    """``ray start --head`` on loopback with every port chosen here (none left at Ray's defaults, which a
    session's other Ray instance may hold) and its own ``temp_dir`` (so its logs are this cluster's alone);
    ports that another process takes in between cause one retry."""
    failure = ""
    for _ in range(2):
        ports = dict(zip(PORT_FLAGS, free_ports(len(PORT_FLAGS))))
        worker_low = worker_range_start(set(ports.values()), ports["--port"])
        args = [
            str(BIN / "ray"),
            "start",
            "--head",
            "--node-ip-address",
            "127.0.0.1",
            "--dashboard-host",
            "127.0.0.1",
            "--include-dashboard",
            "true",
            "--num-cpus",
            "2",
            "--disable-usage-stats",
            "--temp-dir",
            temp_dir,
            "--min-worker-port",
            str(worker_low),
            "--max-worker-port",
            str(worker_low + WORKER_PORTS),
        ]
        args += [part for flag, port in ports.items() for part in (flag, str(port))]
        result = subprocess.run(args, env=env, capture_output=True, text=True, timeout=180)
        if result.returncode == 0:
            return ports
        failure = result.stdout[-2000:] + result.stderr[-4000:]
        subprocess.run([str(BIN / "ray"), "stop", "--force"], env=env, capture_output=True, timeout=120)
    raise AssertionError(f"ray start --head failed twice:\n{failure}")


LOGS_ON_FAILURE = ("job-driver-*.log", "runtime_env*.log", "dashboard_agent.log", "dashboard_JobHead.log", "raylet.err")


def cluster_logs(temp_dir: str, lines: int = 30) -> str:
    """The last ``lines`` of each of the cluster's logs that explain a failed job (driver, runtime
    environment, job agent and head, raylet), for the assertion message."""
    parts = []
    for pattern in LOGS_ON_FAILURE:
        for log in sorted(Path(temp_dir).glob(f"session_*/logs/{pattern}")):
            tail = log.read_text(errors="replace").splitlines()[-lines:]
            parts.append(f"--- {log.name} ---\n" + "\n".join(tail))
    return "\n".join(parts) or f"(no logs under {temp_dir})"


@contextlib.contextmanager
def head_node(extra_env: dict[str, str] | None = None, ports_out: dict | None = None):
    """A fresh single-node cluster; yields (Jobs address, temp dir) and stops it afterwards (every node of it).
    ``extra_env`` reaches its workers; ``ports_out`` receives the head's ports."""
    env = {
        **os.environ,
        "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}",
        "RAY_USAGE_STATS_ENABLED": "0",
        **(extra_env or {}),
    }
    # Ray's token authentication is on by default: `ray start` needs the token that a bare ray.init()
    # would have created (~/.ray/auth_token), so make it first, as a user starting a cluster does.
    subprocess.run([str(BIN / "ray"), "get-auth-token", "--generate"], env=env, capture_output=True, check=True)
    # A short path of its own: Ray's unix sockets live under it (108-byte limit), and its logs are this cluster's.
    temp_dir = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    try:
        ports = start_head(env, temp_dir)
        if ports_out is not None:
            ports_out.update(ports, env=env)
        yield f"http://127.0.0.1:{ports['--dashboard-port']}", temp_dir
    finally:
        subprocess.run([str(BIN / "ray"), "stop", "--force"], env=env, capture_output=True, timeout=120)
        shutil.rmtree(temp_dir, ignore_errors=True)


def submit_and_wait(*configs: Path) -> tuple[list[subprocess.CompletedProcess], str]:
    """`compose submit --wait` of each config in turn on one fresh cluster; the cluster's logs come back when
    the first job failed."""
    with head_node() as (address, temp_dir):
        submitted = [run_cli("submit", str(c), "--address", address, "--wait", "--timeout", "300") for c in configs]
        logs = cluster_logs(temp_dir) if submitted[0].returncode != 0 else ""
    return submitted, logs


def test_submit_runs_the_job_on_the_cluster(small_corpus, tmp_path):
    config = write_config(tmp_path / "run.yaml", small_corpus, {"decode": {}, "catalog": {}}, executor={"kind": "ray"})
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "clip.mp4").write_bytes(b"not a video")
    failing = write_config(
        bad / "run.yaml",
        write_manifest(bad / "manifest.csv", [{"uri": "clip.mp4"}]),
        {"decode": {}},
        executor={"kind": "ray"},
    )
    (submitted, failed), logs = submit_and_wait(config, failing)
    if submitted.returncode != 0:
        # One retry on a fresh cluster, the first failure reported in the test summary: a single-node cluster
        # started beside a test session on two cores once failed a job in CI before its supervisor wrote a line.
        # The job is resumable, so the retry finishes what the first attempt left.
        warnings.warn(
            f"compose submit failed once, retried on a fresh cluster:\n{submitted.stdout}{submitted.stderr}\n{logs}",
            stacklevel=1,
        )
        (submitted, failed), logs = submit_and_wait(config, failing)
    assert submitted.returncode == 0, submitted.stdout + submitted.stderr + "\n" + logs
    job_id = submitted.stdout.splitlines()[0]
    assert job_id.startswith("raysubmit_")
    assert "SUCCEEDED" in submitted.stdout
    assert len(list((tmp_path / "store" / "decode").rglob("_COMPLETE.json"))) == 3
    status = run_cli("status", str(config), check=True).stdout
    assert "decode             3       0        0" in status and "catalog            1       0        0" in status
    # A job whose run fails says so, with Ray's reason, and exits non-zero; the video's failure is in the log.
    assert failed.returncode == 1
    assert (
        "did not succeed: JOB_ENTRYPOINT_COMMAND_ERROR: Job entrypoint command failed with exit code 1" in failed.stderr
    )
    assert "FAILED decode clip" in failed.stdout


NODE_PORT_FLAGS = (
    "--node-manager-port",
    "--object-manager-port",
    "--runtime-env-agent-port",
    "--metrics-export-port",
    "--dashboard-agent-listen-port",
    "--dashboard-agent-grpc-port",
)


def start_worker_node(head: dict, num_cpus: int) -> int:
    """``ray start --address HEAD`` on loopback: a second raylet on this machine, with ports of its own;
    returns its node manager port (which names its raylet process)."""
    ports = dict(zip(NODE_PORT_FLAGS, free_ports(len(NODE_PORT_FLAGS))))
    worker_low = worker_range_start(set(ports.values()) | {v for v in head.values() if isinstance(v, int)}, 7919)
    args = [str(BIN / "ray"), "start", "--address", f"127.0.0.1:{head['--port']}", "--node-ip-address", "127.0.0.1"]
    args += ["--num-cpus", str(num_cpus), "--disable-usage-stats"]
    args += ["--min-worker-port", str(worker_low), "--max-worker-port", str(worker_low + WORKER_PORTS)]
    args += [part for flag, port in ports.items() for part in (flag, str(port))]
    result = subprocess.run(args, env=head["env"], capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-4000:]
    return ports["--node-manager-port"]


def raylet_of(node_manager_port: int):
    """The raylet process serving ``node_manager_port``."""
    import psutil

    raylets = [
        p
        for p in psutil.process_iter(["name", "cmdline"])
        if "raylet" in (p.info["name"] or "")
        and f"--node_manager_port={node_manager_port}" in (p.info["cmdline"] or [])
    ]
    assert len(raylets) == 1, f"expected one raylet on node manager port {node_manager_port}, found {len(raylets)}"
    return raylets[0]


def busy_workers(node_manager_port: int) -> list[str]:
    """The pipeline tasks the node's workers are running now: Ray titles a worker process ``ray::<task>``
    (``ray::Map(_run_task)`` for a Ray Data map task, ``ray::IDLE`` when idle)."""
    import psutil

    titles = []
    for child in raylet_of(node_manager_port).children(recursive=True):
        with contextlib.suppress(psutil.NoSuchProcess):
            title = " ".join(child.cmdline()).strip()
            if title.startswith("ray::Map"):
                titles.append(title)
    return titles


def kill_node(node_manager_port: int) -> int:
    """SIGKILL the raylet serving ``node_manager_port`` and every process under it (its workers and actors), as
    a machine that dies would; returns how many processes were killed."""
    import psutil

    raylet = raylet_of(node_manager_port)
    victims = [raylet, *raylet.children(recursive=True)]
    for process in victims:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.kill()
    return len(victims)


def test_a_worker_node_killed_mid_run_loses_nothing_on_s3(s3_store, small_corpus, tmp_path):
    """Two raylets (a 1-CPU head, a 2-CPU worker node), the store on moto's S3 server on loopback, six videos
    through a slow stage; the worker node is killed while its workers run pipeline tasks (three videos inside
    the slow stage). The run completes on the head: every video finished exactly once, nothing partial is left
    (the run's progress lives on the driver's node, so it survives too)."""
    import pyarrow.fs as pafs

    store, fs = s3_store
    rows = [{"uri": str(small_corpus.parent / f"clip{i % 3}.mp4"), "video_id": f"v{i}"} for i in range(6)]
    corpus = write_manifest(tmp_path / "manifest.csv", rows)
    calls = tmp_path / "calls"
    calls.mkdir()
    stages = {"decode": {}, "tally": {"calls_dir": str(calls), "sleep_s": 6.0}}
    config = write_config(tmp_path / "run.yaml", corpus, stages, store=store, plugins=["helpers.plugin_stages"])
    head: dict = {}
    busy: list[str] = []
    with head_node({"PYTHONPATH": str(TESTS_DIR)}, head):  # the S3 credentials are in the environment
        node = start_worker_node(head, num_cpus=2)
        driver = subprocess.Popen(
            [str(BIN / "compose"), "run", str(config), "--address", f"127.0.0.1:{head['--port']}", "--no-progress"],
            env=head["env"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and driver.poll() is None:
            # three videos inside the slow stage, and the worker node busy with one of them
            if len(read_calls(calls)) >= 3 and (busy := busy_workers(node)):
                break
            time.sleep(0.1)
        started = len(read_calls(calls))
        killed = kill_node(node)
        output, _ = driver.communicate(timeout=300)
    listing = fs.get_file_info(pafs.FileSelector("compose/store/tally", recursive=True, allow_not_found=True))
    assert started >= 3 and busy and killed >= 2, (started, busy, killed, output)  # it died while working
    assert driver.returncode == 0, output
    finished = sorted(i.path.split("/")[3] for i in listing if i.base_name == "_COMPLETE.json")
    assert finished == [f"v{i}" for i in range(6)], output
    assert not [i.path for i in listing if ".tmp-" in i.base_name], "no partial artifact is visible"
    tally_calls = [v for s, v in read_calls(calls) if s == "tally"]
    assert sorted(set(tally_calls)) == [f"v{i}" for i in range(6)]
