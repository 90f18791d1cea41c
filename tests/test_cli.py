"""The README's flow through the real CLI: generate the demo corpus, run, rerun, force, status."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import yaml

from conftest import run_cli, write_config

REPO = Path(__file__).resolve().parents[1]
SMALL = ("--videos", "2", "--seed", "3", "--frames", "12", "--size", "96x72")


def _digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def demo_corpus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    run_cli("synth", "--out", str(out), *SMALL, check=True)
    return out


@pytest.mark.slow
def test_synth_is_deterministic(demo_corpus, tmp_path):
    again = tmp_path / "again"
    run_cli("synth", "--out", str(again), *SMALL, check=True)
    assert _digests(again) == _digests(demo_corpus)
    other = tmp_path / "other"
    made = run_cli(
        "synth", "--out", str(other), "--videos", "2", "--seed", "4", "--frames", "12", "--size", "96x72", check=True
    )
    assert _digests(other)["manifest.csv"] != _digests(demo_corpus)["manifest.csv"]
    lines = [line.split(" (")[0] for line in made.stderr.splitlines() if line.startswith("[")]
    assert lines == ["[1/2] synth_004_000", "[2/2] synth_004_001"], "a line per clip written, in order"


def test_run_rerun_force_and_status(demo_corpus, tmp_path):
    config = write_config(tmp_path / "run.yaml", demo_corpus / "manifest.csv", {"decode": {}, "catalog": {}})
    first = run_cli("run", str(config), "--no-progress", check=True)
    assert "decode             2       0       0" in first.stdout
    second = run_cli("run", str(config), "--no-progress", check=True)
    assert second.stdout.startswith("2 videos, all cached")

    forced = run_cli("run", str(config), "--stage", "catalog", "--force", "--no-progress", check=True)
    assert "decode             0       2       0" in forced.stdout
    assert "catalog            1       0       0" in forced.stdout
    forced = run_cli("run", str(config), "--stage", "decode", "--force", "--no-progress", check=True)
    assert "decode             2       0       0" in forced.stdout
    assert "catalog            1       0       0" in forced.stdout

    status = run_cli("status", str(config), check=True).stdout
    assert "decode             2       0        0" in status and "catalog            1       0        0" in status

    runs = sorted((tmp_path / "store" / "_runs").iterdir())
    assert len(runs) == 4
    saved = json.loads((runs[0] / "config.json").read_text())
    assert saved["stages"]["decode"]["max_frames"] == 300, "the resolved config is saved with every run"


def test_stage_option_limits_the_run_to_its_upstream(demo_corpus, tmp_path):
    config = write_config(tmp_path / "run.yaml", demo_corpus / "manifest.csv", {"decode": {}, "catalog": {}})
    result = run_cli("run", str(config), "--stage", "decode", "--no-progress", check=True)
    assert "catalog" not in result.stdout
    status = run_cli("status", str(config), check=True).stdout
    assert "catalog            0       0        1" in status


def test_unknown_stage_option(demo_corpus, tmp_path):
    config = write_config(tmp_path / "run.yaml", demo_corpus / "manifest.csv", {"decode": {}})
    result = run_cli("run", str(config), "--stage", "mask", "--force")
    assert result.returncode == 2 and "unknown stage(s) ['mask']" in result.stderr
    # On Ray the driver (a child process) finds it and the parent says it, the same way.
    config = write_config(
        tmp_path / "ray.yaml",
        demo_corpus / "manifest.csv",
        {"decode": {}},
        executor={"kind": "ray", "stages": {"dcode": {}}},
    )
    result = run_cli("run", str(config))
    assert result.returncode == 2 and "executor.stages: unknown stage(s) ['dcode']" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_shipped_configs_load(tmp_path):
    """Every shipped run config and training config validates (training configs are named train_*)."""
    from pipeline.config import load_config
    from workers.compose.train_config import load_train_config

    paths = sorted((REPO / "configs").glob("*.yaml")) + sorted((REPO / "configs" / "protocol").glob("*.yaml"))
    paths += sorted((REPO / "configs" / "paper").glob("*.yaml"))
    for path in paths:
        if path.name.startswith("train_") and "run" in yaml.safe_load(path.read_text()):
            config = load_train_config(str(path))
            for run in [config.run] if isinstance(config.run, str) else config.run:
                assert load_config(run).stages, path
        else:
            assert load_config(str(path)).stages, path
    assert {p.name for p in paths} >= {
        "local.yaml",
        "cluster.yaml",
        "selection.yaml",
        "train_cpu.yaml",
        "train_corpus.yaml",
    }


def test_stages_command_lists_installed_stages():
    out = run_cli("stages", check=True).stdout
    assert "decode" in out and "catalog" in out


@pytest.mark.slow
def test_regenerating_the_same_corpus_keeps_the_run_cached(tmp_path):
    out = tmp_path / "demo"
    args = ("synth", "--out", str(out), "--videos", "1", "--frames", "6", "--size", "64x48")
    run_cli(*args, check=True)
    config = write_config(tmp_path / "run.yaml", out / "manifest.csv", {"decode": {}})
    run_cli("run", str(config), "--no-progress", check=True)
    refused = run_cli(*args)
    assert refused.returncode == 2 and f"{out} exists; pass --overwrite to replace it" in refused.stderr
    run_cli(*args, "--overwrite", check=True)
    assert run_cli("run", str(config), "--no-progress", check=True).stdout.startswith("1 video, all cached")


def test_submit_uploads_the_packages_and_the_config_and_no_secret(tmp_path):
    """An allow-list: a working tree's credentials, keys and data stay home; a package's own data/ folder goes."""
    from pipeline.cli import submission_files

    project = tmp_path / "project"
    for name, text in {
        "pyproject.toml": '[tool.setuptools]\npackages = ["pkg", "pkg.data"]\n',
        "pkg/__init__.py": "",
        "pkg/data/table.py": "X = 1\n",
        "pkg/.env": "TOKEN=secret\n",
        "configs/run.yaml": "",
        "data/corpus/manifest.csv": "uri\nv.mp4\n",
        "data/corpus/v.mp4": "video",
        ".env": "AWS_SECRET_ACCESS_KEY=x\n",
        ".aws/credentials": "[default]\n",
        ".ssh/id_rsa": "key",
        ".netrc": "machine x",
    }.items():
        (project / name).parent.mkdir(parents=True, exist_ok=True)
        (project / name).write_text(text)
    config = write_config(
        project / "configs" / "run.yaml", project / "data" / "corpus" / "manifest.csv", {"decode": {}}
    )
    from pipeline.config import load_config

    files = submission_files(str(project), load_config(str(config)))
    assert sorted(files) == sorted(
        ["pyproject.toml", "pkg/__init__.py", "pkg/data/table.py", "configs/run.yaml", "data/corpus/manifest.csv"]
    )


def test_config_explain_lists_every_parameter_of_every_stage_with_its_description():
    from importlib.metadata import entry_points

    from pipeline import registry
    from pipeline.explain import explain

    out = run_cli("config", "explain", check=True).stdout
    shipped = sorted(ep.name for ep in entry_points(group=registry.ENTRY_POINT_GROUP))
    assert len(shipped) >= 12
    sections = dict(explain("run")) | {name: dict(explain(name))[name] for name in shipped}
    for name, parameters in sections.items():
        assert (f"stages.{name}" if name != "run" else "run config (top-level keys)") in out
        for parameter in parameters:
            assert parameter.description, f"{name}: {parameter.key} has no description"
            assert f"  {parameter.key}: {parameter.type}" in out
        if name != "run":  # every field of the stage's own model is there (nested ones as dotted keys)
            fields = registry.get(name).Params.model_fields
            assert all(any(p.key.split(".")[0].split("[")[0] == f for p in parameters) for f in fields), name
    assert "  anchor.gate.reject_sigma" not in out and "  gate.reject_sigma: float = 3.0" in out
    assert "  backend[classical].grabcut_iterations: int = 4" in out
    one = run_cli("config", "explain", "decode", check=True).stdout
    assert one.startswith("stages.decode\n") and "stages.mask" not in one
    wrong = run_cli("config", "explain", "decod")
    assert wrong.returncode == 2 and "did you mean 'decode'?" in wrong.stderr


def test_every_option_of_every_command_says_what_it_does():
    import typer.main

    from pipeline.cli import app, register_commands

    register_commands(app)
    group = typer.main.get_command(app)
    undocumented = []

    def visit(command, path):
        for sub in getattr(command, "commands", {}).values():
            visit(sub, [*path, sub.name])
        for param in command.params:
            if not getattr(param, "help", None) and param.name != "help":
                undocumented.append(f"compose {' '.join(path)} {param.name}")

    visit(group, [])
    assert undocumented == []
