"""A real local Ray cluster: `ray start --head` on 127.0.0.1, `compose submit`, artifacts, `ray stop`."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import run_cli, write_config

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


def start_head(env: dict) -> dict[str, int]:
    """``ray start --head`` on loopback with every port chosen here (none left at Ray's defaults, which a
    session's other Ray instance may hold); ports that another process takes in between cause one retry."""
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


@pytest.fixture
def cluster(tmp_path):
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}", "RAY_USAGE_STATS_ENABLED": "0"}
    # Ray's token authentication is on by default: `ray start` needs the token that a bare ray.init()
    # would have created (~/.ray/auth_token), so make it first, as a user starting a cluster does.
    subprocess.run([str(BIN / "ray"), "get-auth-token", "--generate"], env=env, capture_output=True, check=True)
    ports = start_head(env)
    try:
        yield f"http://127.0.0.1:{ports['--dashboard-port']}"
    finally:
        subprocess.run([str(BIN / "ray"), "stop", "--force"], env=env, capture_output=True, timeout=120)


def test_submit_runs_the_job_on_the_cluster(cluster, small_corpus, tmp_path):
    config = write_config(tmp_path / "run.yaml", small_corpus, {"decode": {}, "catalog": {}}, executor={"kind": "ray"})
    submitted = run_cli("submit", str(config), "--address", cluster, "--wait", "--timeout", "300")
    assert submitted.returncode == 0, submitted.stdout + submitted.stderr
    job_id = submitted.stdout.splitlines()[0]
    assert job_id.startswith("raysubmit_")
    assert "SUCCEEDED" in submitted.stdout
    assert len(list((tmp_path / "store" / "decode").rglob("_COMPLETE.json"))) == 3
    status = run_cli("status", str(config), check=True).stdout
    assert "decode             3       0        0" in status and "catalog            1       0        0" in status
