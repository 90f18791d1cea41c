"""Shared fixtures: tiny clips, corpora, configs and a helper that runs the real ``compose`` CLI."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from helpers.media import write_clip

TESTS_DIR = Path(__file__).resolve().parent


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
