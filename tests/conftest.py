"""Shared fixtures: tiny clips, corpora, configs and a helper that runs the real ``compose`` CLI."""

from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest
import yaml

from helpers.media import write_clip

TESTS_DIR = Path(__file__).resolve().parent


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """``make test`` runs the suite on two pytest-xdist workers (``--dist loadgroup``): a module's tests stay on
    one worker, so its module-scoped fixtures are built once, and the tests that start Ray share one worker and
    run one at a time, so two Ray clusters never compete for the same cores."""
    for item in items:
        group = "ray" if item.get_closest_marker("ray") else item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture
def calls_dir(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "calls"
    folder.mkdir()
    monkeypatch.setenv("COMPOSE_TEST_CALLS", str(folder))
    monkeypatch.delenv("COMPOSE_TEST_CRASH", raising=False)
    return folder


def write_manifest(path: Path, rows: list[dict]) -> Path:
    fields = sorted({k for row in rows for k in row}, key=lambda k: (k != "uri", k))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    return path


@pytest.fixture
def small_corpus(tmp_path) -> Path:
    """Three tiny clips and a manifest; returns the manifest path."""
    folder = tmp_path / "corpus"
    folder.mkdir()
    rows = []
    for i, frames in enumerate((6, 8, 10)):
        write_clip(folder / f"clip{i}.mp4", frames=frames)
        rows.append({"uri": f"clip{i}.mp4", "prompt": f"task {i}"})
    return write_manifest(folder / "manifest.csv", rows)


def write_config(path: Path, corpus: Path, stages: dict, store: Path | None = None, **extra) -> Path:
    config = {"store": str(store or path.parent / "store"), "corpus": str(corpus), "stages": stages, **extra}
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def run_cli(*args: str, env: dict | None = None, check: bool = False) -> subprocess.CompletedProcess:
    """Run ``compose`` as a user would, in a fresh process."""
    full_env = {**os.environ, "PYTHONPATH": str(TESTS_DIR), **(env or {})}
    compose = os.path.join(os.path.dirname(sys.executable), "compose")
    result = subprocess.run([compose, *args], capture_output=True, text=True, env=full_env, timeout=300)
    if check and result.returncode != 0:
        raise AssertionError(
            f"compose {' '.join(args)} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}"
        )
    return result


@pytest.fixture(scope="session")
def synth_corpus(tmp_path_factory) -> Path:
    """Two short synthetic clips with ground truth, shared by the tests of the later stages."""
    from workers.synth import SynthSpec, write_corpus

    out = tmp_path_factory.mktemp("synth_corpus")
    write_corpus(str(out), SynthSpec(videos=2, seed=3, frames=16, width=128, height=96))
    return out


PERCEPTION_STAGES = {
    "decode": {},
    "mask": {"backend": {"name": "synthetic"}},
    "pointmap": {"backend": {"name": "synthetic"}},
    "hands": {"backend": {"name": "synthetic"}},
}


CREDENTIALS = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1"}


@pytest.fixture
def s3_store(monkeypatch):
    """A bucket ``compose`` on moto's S3 server on loopback, its credentials in the environment; yields the
    store URL (``s3://compose/store?...``) and a filesystem on the server."""
    import pyarrow.fs as pafs
    from moto.server import ThreadedMotoServer

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=port)
    server.start()
    for key, value in CREDENTIALS.items():
        monkeypatch.setenv(key, value)
    fs = pafs.S3FileSystem(
        endpoint_override=f"127.0.0.1:{port}",
        scheme="http",
        region="us-east-1",
        access_key="testing",
        secret_key="testing",
        allow_bucket_creation=True,
    )
    fs.create_dir("compose")
    try:
        yield f"s3://compose/store?endpoint_override=127.0.0.1:{port}&scheme=http&region=us-east-1", fs
    finally:
        # moto keeps its buckets in process memory, shared by every server it starts: empty them for the next test
        urllib.request.urlopen(urllib.request.Request(f"http://127.0.0.1:{port}/moto-api/reset", method="POST"))
        server.stop()
