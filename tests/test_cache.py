"""Caching: a rerun does no stage work; forcing or changing a stage reruns it and its downstream only."""

from __future__ import annotations

import os

import yaml

from pipeline.config import load_config
from pipeline.executor import InProcessExecutor
from pipeline.summary import VerdictTally

from conftest import write_config
from helpers.plugin_stages import read_calls

STAGES = {"decode": {"max_frames": 300}, "tally": {"scale": 1.0}, "tally_summary": {}}


def run(config_path, **kwargs):
    return InProcessExecutor(load_config(str(config_path)), progress=False, **kwargs).run()


def calls_by_stage(calls_dir) -> dict[str, int]:
    counts: dict[str, int] = {}
    for stage, _ in read_calls(calls_dir):
        counts[stage] = counts.get(stage, 0) + 1
    return counts


def reset_calls(calls_dir) -> None:
    (calls_dir / "calls.log").unlink(missing_ok=True)


def test_second_run_does_no_stage_work(tmp_path, small_corpus, calls_dir):
    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    first = run(config)
    assert first.stages["decode"].done == 3 and first.stages["tally"].done == 3
    assert calls_by_stage(calls_dir) == {"tally": 3, "tally_summary": 1}
    reset_calls(calls_dir)
    second = run(config)
    assert read_calls(calls_dir) == []
    assert all(c.done == 0 and c.cached > 0 for c in second.stages.values())
    assert second.all_cached
    assert second.render().startswith("3 videos, all cached")


def test_verdicts_are_counted_for_done_and_cached_videos_and_in_the_status(tmp_path, small_corpus, calls_dir):
    from pipeline.status import collect_status

    stages = {**STAGES, "tally": {"long_frames": 7}}
    config = write_config(tmp_path / "run.yaml", small_corpus, stages, plugins=["helpers.plugin_stages"])
    first = run(config)
    assert first.verdicts["tally"] == {"short": VerdictTally(1, ["clip0"]), "long": VerdictTally(2, ["clip1", "clip2"])}
    assert "tally: 2 long; 1 short (clip0)" in first.render().splitlines()
    second = run(config)
    assert second.all_cached and second.verdicts == first.verdicts
    assert second.render().splitlines()[1] == "tally: 2 long; 1 short (clip0)"
    assert "tally: 2 long; 1 short (clip0)" in collect_status(load_config(str(config))).render().splitlines()


def test_force_reruns_stage_and_downstream_only(tmp_path, small_corpus, calls_dir):
    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    run(config)
    reset_calls(calls_dir)
    forced = run(config, force={"tally"})
    assert forced.stages["decode"].done == 0 and forced.stages["decode"].cached == 3
    assert calls_by_stage(calls_dir) == {"tally": 3, "tally_summary": 1}
    reset_calls(calls_dir)
    forced = run(config, force={"decode"})
    assert forced.stages["decode"].done == 3
    assert calls_by_stage(calls_dir) == {"tally": 3, "tally_summary": 1}


def _edit_stage(config, stage, **params):
    data = yaml.safe_load(config.read_text())
    data["stages"][stage].update(params)
    config.write_text(yaml.safe_dump(data, sort_keys=False))


def test_parameter_change_invalidates_stage_and_downstream(tmp_path, small_corpus, calls_dir):
    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    run(config)
    reset_calls(calls_dir)
    _edit_stage(config, "tally", scale=2.0)
    changed = run(config)
    assert changed.stages["decode"].cached == 3 and changed.stages["decode"].done == 0
    assert calls_by_stage(calls_dir) == {"tally": 3, "tally_summary": 1}
    reset_calls(calls_dir)
    _edit_stage(config, "decode", long_side=32)
    changed = run(config)
    assert changed.stages["decode"].done == 3
    assert calls_by_stage(calls_dir) == {"tally": 3, "tally_summary": 1}
    reset_calls(calls_dir)
    _edit_stage(config, "decode", long_side=640)
    _edit_stage(config, "tally", scale=1.0)
    back = run(config)
    assert back.all_cached, "returning to the first parameters finds the first results again"


def test_changed_source_file_reruns_that_video_only(tmp_path, small_corpus, calls_dir):
    from helpers.media import write_clip

    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    run(config)
    reset_calls(calls_dir)
    write_clip(small_corpus.parent / "clip1.mp4", frames=12)
    rerun = run(config)
    assert rerun.stages["decode"].done == 1 and rerun.stages["decode"].cached == 2
    assert sorted(read_calls(calls_dir)) == [("tally", "clip1"), ("tally_summary", "_corpus")]


def test_a_video_replaced_by_one_of_the_same_size_and_time_is_noticed_with_a_content_fingerprint(tmp_path):
    from conftest import write_manifest
    from helpers.media import write_clip

    folder = tmp_path / "corpus"
    folder.mkdir()
    clip = write_clip(folder / "a.mp4", frames=6)
    other = write_clip(tmp_path / "other.mp4", frames=6, width=64, height=48, fps=30.0)
    manifest = write_manifest(folder / "manifest.csv", [{"uri": "a.mp4"}])
    runs = {}
    for mode in ("stat", "sample"):
        config = write_config(
            tmp_path / f"{mode}.yaml", manifest, {"decode": {}}, store=tmp_path / mode, fingerprint=mode
        )
        InProcessExecutor(load_config(str(config)), progress=False).run()
        runs[mode] = config
    stamp = os.stat(clip)
    data = bytearray(other.read_bytes())
    data = (data + bytes(max(0, stamp.st_size - len(data))))[: stamp.st_size]
    clip.write_bytes(bytes(data))
    os.utime(clip, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))
    assert os.stat(clip).st_size == stamp.st_size and os.stat(clip).st_mtime_ns == stamp.st_mtime_ns
    stat_rerun = InProcessExecutor(load_config(str(runs["stat"])), progress=False).run()
    sample_rerun = InProcessExecutor(load_config(str(runs["sample"])), progress=False).run()
    assert stat_rerun.stages["decode"].cached == 1, "size and time alone cannot see the swap"
    assert sample_rerun.stages["decode"].cached == 0, "the content sample does"


def completion_reads(monkeypatch) -> list[str]:
    """Every completion or failure record read from the store from now on."""
    from pipeline.store import Store

    reads: list[str] = []
    read_bytes = Store.read_bytes

    def counting(self, path):
        if path.endswith(("_COMPLETE.json", "_FAILED.json")):
            reads.append(path)
        return read_bytes(self, path)

    monkeypatch.setattr(Store, "read_bytes", counting)
    return reads


def test_status_and_a_cached_run_read_the_state_index_not_each_slot(tmp_path, small_corpus, calls_dir, monkeypatch):
    from pipeline.status import collect_status

    stages = {**STAGES, "tally": {"long_frames": 7}}
    config = write_config(tmp_path / "run.yaml", small_corpus, stages, plugins=["helpers.plugin_stages"])
    first = run(config)
    reads = completion_reads(monkeypatch)
    status = collect_status(load_config(str(config)))
    assert status.stages["tally"].done == 3 and status.verdicts == first.verdicts
    second = run(config)
    assert second.all_cached and second.verdicts == first.verdicts
    assert [r for r in reads if "/_corpus/" not in r] == [], "per-video state comes from one listing per stage"


def test_an_index_is_built_once_from_the_records_of_a_store_without_one(tmp_path, small_corpus, calls_dir):
    import shutil

    from pipeline.status import collect_status

    stages = {**STAGES, "tally": {"long_frames": 7}}
    config = write_config(tmp_path / "run.yaml", small_corpus, stages, plugins=["helpers.plugin_stages"])
    first = run(config)
    before = collect_status(load_config(str(config))).render()
    for stage in ("decode", "tally"):
        shutil.rmtree(tmp_path / "store" / stage / "_index")
    assert collect_status(load_config(str(config))).render() == before, "without an index: each slot's records"
    reset_calls(calls_dir)
    rerun = run(config)
    assert rerun.all_cached and rerun.verdicts == first.verdicts and read_calls(calls_dir) == []
    markers = sorted(os.listdir(tmp_path / "store" / "tally" / "_index"))
    assert markers[0] == "_BUILT" and len(markers) == 4 and all(m.split("~")[2] == "done" for m in markers[1:])
    assert collect_status(load_config(str(config))).render() == before


def test_a_marker_lost_in_a_crash_is_restored_and_a_failed_rerun_is_never_shown_done(
    tmp_path, small_corpus, calls_dir, monkeypatch
):
    from pipeline.status import collect_status

    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    run(config)
    index = tmp_path / "store" / "tally" / "_index"
    [clip1] = [m for m in os.listdir(index) if m.startswith("clip1~")]
    (index / clip1).unlink()  # as if the run had ended between clip1's completion record and its marker
    assert collect_status(load_config(str(config))).stages["tally"].done == 2
    reset_calls(calls_dir)
    assert run(config).stages["tally"].cached == 3 and read_calls(calls_dir) == [], "its record says it is done"
    assert (index / clip1).exists()
    monkeypatch.setenv("COMPOSE_TEST_CRASH", "raise:clip1")  # the same slots (same keys), forced, clip1 failing
    assert run(config, force={"tally"}).stages["tally"].failed == 1
    status = collect_status(load_config(str(config)))
    assert (status.stages["tally"].done, status.stages["tally"].failed) == (2, 1)
    assert [(f.video_id, f.code) for f in status.failures] == [("clip1", "error")]


def test_shards_split_the_corpus_between_drivers_and_an_unsharded_run_finishes_it(tmp_path, small_corpus, calls_dir):
    from conftest import run_cli

    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    shards: list[list[str]] = []
    for index in range(3):
        reset_calls(calls_dir)
        result = run_cli("run", str(config), "--no-progress", "--shard", f"{index}/3", check=True)
        assert f"(shard {index}/3)" in result.stdout and "not run in a shard: tally_summary" in result.stdout
        shards.append(sorted(v for s, v in read_calls(calls_dir) if s == "tally"))
        assert ("tally_summary", "_corpus") not in read_calls(calls_dir)
    assert sorted(v for shard in shards for v in shard) == ["clip0", "clip1", "clip2"], "each video in one shard"
    reset_calls(calls_dir)
    finished = run(config)
    assert finished.stages["tally"].cached == 3 and finished.stages["tally_summary"].done == 1
    assert read_calls(calls_dir) == [("tally_summary", "_corpus")]
    bad = run_cli("run", str(config), "--shard", "3/3")
    assert bad.returncode == 2 and "expected I/N with 0 <= I < N" in bad.stderr


def test_status_reads_the_first_failures_and_counts_the_rest_unless_asked_for_all(
    tmp_path, small_corpus, calls_dir, monkeypatch
):
    from pipeline.status import collect_status

    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    monkeypatch.setenv("COMPOSE_TEST_CRASH", "raise:clip0,raise:clip1,raise:clip2")
    assert run(config).stages["tally"].failed == 3
    monkeypatch.setattr("pipeline.status.SHOWN_FAILURES", 2)
    status = collect_status(load_config(str(config)))
    assert status.stages["tally"].failed == 3 and status.failures_total == 3
    assert [f.video_id for f in status.failures] == ["clip0", "clip1"]
    assert "... and 1 more failure (`compose status CONFIG --all-failures` lists every one)" in status.render()
    every = collect_status(load_config(str(config)), all_failures=True)
    assert [f.video_id for f in every.failures] == ["clip0", "clip1", "clip2"] and "more failure" not in every.render()
