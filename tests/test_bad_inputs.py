"""Every way a corpus entry can be unusable gets its own status message; the other videos finish."""

from __future__ import annotations

from pipeline.config import load_config
from pipeline.executor import InProcessExecutor
from pipeline.status import collect_status

from conftest import run_cli, write_config, write_manifest
from helpers.media import write_bad_inputs, write_clip

EXPECTED_MESSAGE = {
    "corrupt": "is damaged",
    "truncated": "of the 24 frames its index lists: it was cut short",
    "empty": "is empty (0 bytes)",
    "not_video": "is not a video file",
    "unreadable": "is a directory",
    "missing": "does not exist",
}


def test_each_bad_input_has_its_own_message_and_good_videos_finish(tmp_path):
    folder = tmp_path / "corpus"
    folder.mkdir()
    good = write_clip(folder / "good.mp4", frames=8)
    bad = write_bad_inputs(folder / "bad", good)
    rows = [{"uri": str(good), "video_id": "good"}] + [{"uri": str(p), "video_id": code} for code, p in bad.items()]
    manifest = write_manifest(folder / "manifest.csv", rows)
    config = write_config(tmp_path / "run.yaml", manifest, {"decode": {}, "catalog": {}})

    summary = InProcessExecutor(load_config(str(config)), progress=False).run()
    assert summary.stages["decode"].done == 1 and summary.stages["decode"].failed == len(bad)
    assert summary.stages["catalog"].done == 1
    by_video = {f.video_id: f for f in summary.failures}
    assert set(by_video) == set(bad)
    for code, failure in by_video.items():
        assert failure.stage == "decode"
        assert failure.code == code, (code, failure.message)
        assert EXPECTED_MESSAGE[code] in failure.message
        assert str(bad[code]) in failure.message, "the message names the file"

    report = collect_status(load_config(str(config)))
    assert (report.stages["decode"].done, report.stages["decode"].failed) == (1, len(bad))
    assert {(f.video_id, f.code) for f in report.failures} == {(c, c) for c in bad}

    cli = run_cli("status", str(config), check=True).stdout
    for code in bad:
        assert f"FAILED decode {code} [{code}]" in cli

    bad["empty"].write_bytes(good.read_bytes())
    rerun = InProcessExecutor(load_config(str(config)), progress=False).run()
    assert rerun.stages["decode"].cached == 1, "the good video is not decoded again"
    assert rerun.stages["decode"].done == 1, "the repaired video now decodes"
    assert rerun.stages["decode"].failed == len(bad) - 1, "the still-bad ones are retried and fail again"


def test_cli_run_exits_nonzero_and_lists_failures(tmp_path):
    folder = tmp_path / "corpus"
    folder.mkdir()
    write_clip(folder / "good.mp4", frames=4)
    (folder / "broken.mp4").write_bytes(b"")
    config = write_config(tmp_path / "run.yaml", folder, {"decode": {}})
    result = run_cli("run", str(config), "--no-progress")
    assert result.returncode == 1
    assert "FAILED decode broken [empty]" in result.stdout
    assert (result.stdout + result.stderr).count("is empty (0 bytes)") == 1, "each error is said once"
    per_video = [line for line in result.stderr.splitlines() if line.startswith("[")]
    assert per_video == ["[1/2] broken: decode failed [empty]", per_video[1]]
    assert per_video[1].startswith("[2/2] good: 1 done (")
