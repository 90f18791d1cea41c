"""Bad config values give errors that name the file and the key."""

from __future__ import annotations

import json
from importlib.metadata import entry_points

import pytest

from pipeline.config import ConfigError, load_config
from pipeline.executor import InProcessExecutor
from pipeline.graph import GraphError
from pipeline.registry import ENTRY_POINT_GROUP

from conftest import run_cli, write_config


def _config(tmp_path, text: str):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


BASE = "store: store\ncorpus: corpus\n"


@pytest.mark.parametrize(
    "text, expected",
    [
        (BASE + "stages: {decode: {}}\nstgaes: {}\n", "bad.yaml: stgaes: unknown key"),
        (BASE + "stages: {decode: {max_frame: 10}}\n", "bad.yaml: stages.decode.max_frame: unknown key"),
        (
            BASE + "stages: {decode: {max_frames: lots}}\n",
            "bad.yaml: stages.decode.max_frames: Input should be a valid integer",
        ),
        (
            BASE + "stages: {decode: {max_frames: 0}}\n",
            "bad.yaml: stages.decode.max_frames: Input should be greater than or equal to 1",
        ),
        (BASE + "stages: {decode: {default_hfov_deg: 200}}\n", "bad.yaml: stages.decode.default_hfov_deg"),
        (
            BASE + "stages: {decode: {max_frames: true}}\n",
            "bad.yaml: stages.decode.max_frames: expected a number",
        ),
        (BASE + "stages: {decod: {}}\n", "bad.yaml: stages.decod: no stage named 'decod'; did you mean 'decode'?"),
        (
            BASE + "stages: {decode: {}, anchor: {gate: {reject_sigma: 0}}}\n",
            "bad.yaml: stages.anchor.gate.reject_sigma: Input should be greater than 0",
        ),
        (
            BASE + "stages: {decode: {}, anchor: {confidence: {confident_degs: 6}}}\n",
            "bad.yaml: stages.anchor.confidence.confident_degs: unknown key",
        ),
        (
            BASE + "stages: {decode: {}, lerobot: {min_confident_share: 1.5}}\n",
            "bad.yaml: stages.lerobot.min_confident_share: Input should be less than or equal to 1",
        ),
        (BASE + "stages: {}\n", "bad.yaml: stages: list at least one stage"),
        ("corpus: c\nstages: {decode: {}}\n", "bad.yaml: store: Field required"),
        (BASE + "seed: 1\nstages: {decode: {}}\n", "bad.yaml: seed: unknown key"),
        (BASE + "fingerprint: fast\nstages: {decode: {}}\n", "bad.yaml: fingerprint: Input should be 'auto'"),
        (BASE + "executor: {kind: slurm}\nstages: {decode: {}}\n", "bad.yaml: executor.kind"),
        (
            BASE + "plugins: [no_such_module_here]\nstages: {decode: {}}\n",
            "bad.yaml: plugins: cannot import 'no_such_module_here'",
        ),
        ("store: [unclosed\n", "bad.yaml: not valid YAML"),
        ("- a list\n", "bad.yaml: the top level must be a mapping"),
    ],
)
def test_bad_config_names_file_and_key(tmp_path, text, expected):
    with pytest.raises(ConfigError) as info:
        load_config(str(_config(tmp_path, text)))
    assert expected in str(info.value)


def test_every_mistake_in_a_config_is_reported_at_once_with_a_suggestion(tmp_path):
    text = (
        BASE + "executor: {quarantine_afer: 2}\n"
        "stages:\n"
        "  decode: {max_frame: 10}\n"
        "  mask: {backend: {name: synthetc}}\n"
        "  pointmap: {backend: {name: synthetic, depth_nose: 0.1}}\n"
        "  anchr: {}\n"
    )
    result = run_cli("run", str(_config(tmp_path, text)))
    shipped = sorted(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    lines = result.stderr.removeprefix("error: ").splitlines()
    path = tmp_path / "bad.yaml"
    assert lines == [
        f"{path}: executor.quarantine_afer: unknown key; did you mean 'quarantine_after'?",
        f"{path}: stages.decode.max_frame: unknown key; did you mean 'max_frames'?",
        f"{path}: stages.mask.backend: unknown mask backend 'synthetc'; did you mean 'synthetic'? (available: "
        "classical, provided, rgbd, sam2, sam3, synthetic) (got {'name': 'synthetc'})",
        f"{path}: stages.pointmap.backend.depth_nose: unknown key; did you mean 'depth_noise'?",
        f"{path}: stages.anchr: no stage named 'anchr'; did you mean 'anchor'? (available: {', '.join(shipped)})",
    ]


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(str(tmp_path / "nope.yaml"))


def test_stage_without_its_input_is_a_graph_error(tmp_path, small_corpus):
    config = write_config(tmp_path / "run.yaml", small_corpus, {"catalog": {}})
    with pytest.raises(
        GraphError, match=r"stage 'catalog' reads decode/video\.parquet, but stage 'decode' is not listed"
    ):
        InProcessExecutor(load_config(str(config)))


def test_relative_paths_resolve_against_the_config_file(tmp_path, small_corpus):
    folder = tmp_path / "configs"
    folder.mkdir()
    path = folder / "run.yaml"
    path.write_text(f"store: ../store\ncorpus: {small_corpus}\nstages: {{decode: {{}}}}\n")
    loaded = load_config(str(path))
    assert loaded.run.store == str(tmp_path / "store")
    assert loaded.resolved()["stages"]["decode"]["max_frames"] == 300


def test_cli_reports_config_error_without_traceback(tmp_path):
    path = _config(tmp_path, BASE + "stages: {decode: {max_frame: 1}}\n")
    result = run_cli("run", str(path))
    assert result.returncode == 2
    assert "error: " in result.stderr and "stages.decode.max_frame: unknown key" in result.stderr
    assert "Traceback" not in result.stderr


def test_an_unreachable_store_is_said_to_be_unreachable_and_its_credentials_are_never_written(tmp_path, small_corpus):
    """status used to report every video pending (exit 0) on a store it could not read; run records keep no secret."""
    from pipeline.store import redact_uri

    from conftest import run_cli, write_config

    unreachable = "s3://bucket/runs?endpoint_override=127.0.0.1:9&scheme=http&region=us-east-1"
    config = write_config(tmp_path / "s3.yaml", small_corpus, {"decode": {}}, store=unreachable)
    result = run_cli(
        "status",
        str(config),
        env={"AWS_ACCESS_KEY_ID": "k", "AWS_SECRET_ACCESS_KEY": "s", "AWS_EC2_METADATA_DISABLED": "true"},
    )
    assert result.returncode == 1 and "cannot read the store s3://bucket/runs" in result.stderr, result.stderr
    assert (
        redact_uri("s3://AKIA:SECRET@bucket/x?secret_key=abc&region=eu") == "s3://***@bucket/x?secret_key=***&region=eu"
    )
    (tmp_path / "a_file").write_text("not a folder")
    config = write_config(tmp_path / "blocked.yaml", small_corpus, {"decode": {}}, store=tmp_path / "a_file" / "store")
    result = run_cli("run", str(config), "--no-progress")
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert f"error: cannot write the store {tmp_path / 'a_file' / 'store'} (" in result.stderr
    config = write_config(tmp_path / "local.yaml", small_corpus, {"decode": {}}, store=tmp_path / "store")
    run_cli("run", str(config), "--no-progress", check=True)
    saved = next((tmp_path / "store" / "_runs").iterdir()) / "config.json"
    assert json.loads(saved.read_text())["store"] == str(tmp_path / "store")


def test_overlong_video_ids_are_refused_before_they_reach_the_store(tmp_path):
    from pipeline.corpus import CorpusError, load_corpus

    from conftest import write_manifest

    manifest = write_manifest(tmp_path / "m.csv", [{"uri": "a.mp4", "video_id": "v" * 300}])
    with pytest.raises(CorpusError, match="is 300 characters long"):
        load_corpus(str(manifest))
