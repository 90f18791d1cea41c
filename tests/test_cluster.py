"""A real local Ray cluster: `ray start --head` on 127.0.0.1, `compose submit`, artifacts, `ray stop`."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import run_cli, write_config

BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def cluster(tmp_path):
    gcs, dashboard = free_port(), free_port()
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}", "RAY_USAGE_STATS_ENABLED": "0"}
    subprocess.run(
        [str(BIN / "ray"), "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(gcs),
         "--dashboard-host", "127.0.0.1", "--dashboard-port", str(dashboard), "--include-dashboard", "true",
         "--num-cpus", "2", "--disable-usage-stats"],
        check=True, env=env, capture_output=True, timeout=180,
    )
    try:
        yield f"http://127.0.0.1:{dashboard}"
    finally:
        subprocess.run([str(BIN / "ray"), "stop", "--force"], env=env, capture_output=True, timeout=120)


def test_submit_runs_the_job_on_the_cluster(cluster, small_corpus, tmp_path):
    config = write_config(tmp_path / "run.yaml", small_corpus, {"decode": {}, "catalog": {}},
                          executor={"kind": "ray"})
    submitted = run_cli("submit", str(config), "--address", cluster, "--wait", "--timeout", "300")
    assert submitted.returncode == 0, submitted.stdout + submitted.stderr
    job_id = submitted.stdout.splitlines()[0]
    assert job_id.startswith("raysubmit_")
    assert "SUCCEEDED" in submitted.stdout
    assert len(list((tmp_path / "store" / "decode").rglob("_COMPLETE.json"))) == 3
    status = run_cli("status", str(config), check=True).stdout
    assert "decode             3       0        0" in status and "catalog            1       0        0" in status
