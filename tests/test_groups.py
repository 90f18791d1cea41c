"""The driver's walk of a corpus in bounded groups: a large corpus spilled to hash buckets gives the same
slots, states and run results as the whole corpus held at once."""

from __future__ import annotations

import json

import pytest

from pipeline.config import load_config
from pipeline.corpus import CorpusError
from pipeline.executor import InProcessExecutor
from pipeline.groups import CorpusGroups
from pipeline.index import BUILT, StateIndex
from pipeline.status import collect_status
from pipeline.store import Store
from pipeline.summary import RunSummary, add_verdict, describe_verdicts

from conftest import write_config, write_manifest
from helpers.plugin_stages import read_calls

STAGES = {"decode": {"max_frames": 300}, "tally": {"long_frames": 7}, "tally_summary": {}}


def marked_index(tmp_path, done: dict[str, str]) -> StateIndex:
    """A built index of stage ``s`` marking each ``video_id: key`` of ``done``, plus one failed slot."""
    index = StateIndex(Store(str(tmp_path / "store")))
    for video_id, key in done.items():
        index.mark_done("s", video_id, key, "ok" if video_id.endswith("3") else None)
    index.mark_failed("s", "v0001", "f" * 20)
    index._put("s", BUILT)
    return index


def test_a_large_corpus_is_walked_in_buckets_holding_every_video_once_with_its_markers(tmp_path):
    manifest = write_manifest(tmp_path / "m.csv", [{"uri": f"v{i:04d}.mp4"} for i in range(50)])
    done = {f"v{i:04d}": f"{i:020x}" for i in range(0, 50, 3)}
    whole = CorpusGroups(str(manifest), marked_index(tmp_path, done), ["s"])
    buckets = CorpusGroups(str(manifest), StateIndex(Store(str(tmp_path / "store"))), ["s"], group_videos=8)
    (group,) = list(whole)
    groups = list(buckets)
    assert whole.count == buckets.count == 50 and len(groups) == 13
    assert all(len(g.videos) <= 12 for g in groups)  # about 4 a bucket: what the driver holds
    walked = [v for g in groups for v in g.videos]
    assert sorted(v.video_id for v in walked) == [v.video_id for v in group.videos]
    for g in groups:
        assert [v.video_id for v in g.videos] == sorted(v.video_id for v in g.videos)
        for v in g.videos:
            key = done.get(v.video_id, "0" * 20)
            assert g.entry("s", v.video_id, key) == group.entry("s", v.video_id, key)
            assert (g.done("s", v.video_id, key) is not None) == (v.video_id in done)
    assert group.entry("s", "v0003", done["v0003"]).verdict == "ok"
    assert next(g for g in groups if any(v.video_id == "v0001" for v in g.videos)).entry("s", "v0001", "f" * 20)


def test_an_unbuilt_index_and_a_shard_are_kept_in_buckets(tmp_path):
    manifest = write_manifest(tmp_path / "m.csv", [{"uri": f"v{i:04d}.mp4"} for i in range(40)])
    index = StateIndex(Store(str(tmp_path / "store")))
    shards = [CorpusGroups(str(manifest), index, ["s"], shard=(i, 3), group_videos=4) for i in range(3)]
    assert sum(s.count for s in shards) == 40
    ids = [v.video_id for s in shards for g in s for v in g.videos]
    assert sorted(ids) == [f"v{i:04d}" for i in range(40)]
    assert all(g.listings == {"s": None} for g in shards[0])


def test_a_duplicate_id_in_a_large_corpus_is_refused_before_anything_runs(tmp_path):
    rows = [{"uri": f"a/v{i:04d}.mp4"} for i in range(30)] + [{"uri": "b/v0017.mp4"}]
    manifest = write_manifest(tmp_path / "m.csv", rows)
    with pytest.raises(CorpusError, match=r"duplicate video_id 'v0017' .*a/v0017\.mp4.*b/v0017\.mp4"):
        CorpusGroups(str(manifest), StateIndex(Store(str(tmp_path / "store"))), ["s"], group_videos=4)


def test_a_run_walked_in_buckets_matches_a_run_over_the_whole_corpus(tmp_path, small_corpus, calls_dir, monkeypatch):
    def run(folder):
        config = write_config(folder / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
        return config, InProcessExecutor(load_config(str(config)), progress=False).run()

    (tmp_path / "whole").mkdir()
    (tmp_path / "buckets").mkdir()
    _, whole = run(tmp_path / "whole")
    monkeypatch.setattr("pipeline.groups.GROUP_VIDEOS", 2)  # three videos: two buckets
    monkeypatch.setattr(InProcessExecutor, "run_batch", 1)  # and one video a batch
    (calls_dir / "calls.log").unlink()
    config, buckets = run(tmp_path / "buckets")
    assert {n: (c.done, c.failed) for n, c in buckets.stages.items()} == {
        "decode": (3, 0),
        "tally": (3, 0),
        "tally_summary": (1, 0),
    }
    assert buckets.verdicts == whole.verdicts
    assert sorted(stage for stage, _ in read_calls(calls_dir)) == ["tally"] * 3 + ["tally_summary"]
    status = collect_status(load_config(str(config)))
    assert status.stages["tally"].done == 3 and status.stages["tally_summary"].done == 1
    (calls_dir / "calls.log").unlink()
    rerun = InProcessExecutor(load_config(str(config)), progress=False).run()
    assert rerun.all_cached and read_calls(calls_dir) == [] and rerun.verdicts == whole.verdicts
    whole_summary = sorted((tmp_path / "whole" / "store" / "tally_summary").rglob("*.parquet"))
    bucket_summary = sorted((tmp_path / "buckets" / "store" / "tally_summary").rglob("*.parquet"))
    assert [p.read_bytes() for p in whole_summary] == [p.read_bytes() for p in bucket_summary]


def test_verdicts_hold_a_count_and_the_first_videos_whatever_the_corpus_size():
    verdicts: dict = {}
    for i in (17, 3, 250, 9, 41, 2, 88, 5, 13, 1, 999, 7, 60, 30, 4, 11, 8, 6, 12, 10):
        add_verdict(verdicts, "feasibility", "retimed", f"v{i:04d}")
    add_verdict(verdicts, "feasibility", "passed", "v0500")
    retimed = verdicts["feasibility"]["retimed"]
    assert retimed.count == 20 and retimed.videos == [f"v{i:04d}" for i in range(1, 9)]
    assert describe_verdicts(verdicts["feasibility"]) == "20 retimed; 1 passed (v0500)"
    verdicts["feasibility"]["passed"].count = 30  # the most common is counted, the others named
    assert describe_verdicts(verdicts["feasibility"]).startswith(
        "30 passed; 20 retimed (v0001, v0002, v0003, v0004, v0005, v0006, v0007, v0008 and 12 more)"
    )
    summary = RunSummary(run_id="r", videos=21, stages={}, verdicts=verdicts)
    assert RunSummary.from_json(summary.to_json()).verdicts == verdicts
    old = {**summary.to_json(), "verdicts": {"feasibility": {"passed": ["b", "a"]}}}  # a summary from before
    assert RunSummary.from_json(old).verdicts["feasibility"]["passed"].videos == ["a", "b"]


def test_a_run_summary_keeps_the_first_failures_and_counts_every_one():
    from pipeline.executor import record
    from pipeline.runner import Outcome
    from pipeline.summary import SHOWN_FAILURES, StageCounters

    summary = RunSummary(run_id="r", videos=SHOWN_FAILURES + 30, stages={"decode": StageCounters()})
    for i in range(SHOWN_FAILURES + 30):
        record(summary, Outcome("decode", f"v{i:04d}", "failed", code="unreadable", message=f"v{i:04d}: no stream"))
    assert summary.failed and summary.failures_total == SHOWN_FAILURES + 30
    assert [f.video_id for f in summary.failures] == [f"v{i:04d}" for i in range(SHOWN_FAILURES)]
    assert summary.stages["decode"].failures_by_code == {"unreadable": SHOWN_FAILURES + 30}
    text = summary.render()
    assert text.count("FAILED decode") == SHOWN_FAILURES
    assert "... and 30 more failures (`compose status CONFIG --all-failures` lists every one" in text
    again = RunSummary.from_json(summary.to_json())
    assert again.failures_total == SHOWN_FAILURES + 30 and again.failures == summary.failures
    older = {k: v for k, v in summary.to_json().items() if k != "failures_total"}  # a summary from before the count
    assert RunSummary.from_json(older).failures_total == SHOWN_FAILURES


def test_a_corpus_stage_records_how_many_videos_it_read_not_every_videos_key(tmp_path, small_corpus, calls_dir):
    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    InProcessExecutor(load_config(str(config)), progress=False).run()
    [record_path] = (tmp_path / "store" / "tally_summary").rglob("_COMPLETE.json")
    record = json.loads(record_path.read_text())
    assert record["inputs"] == {"tally": {"videos": 3}}, "the record's key already hashes the inputs' keys"
    assert record_path.parent.name == record["key"]


def test_a_corpus_stage_sees_its_upstream_slots_made_one_at_a_time_from_their_keys(tmp_path, small_corpus, calls_dir):
    from pipeline.artifact import ArtifactDir
    from pipeline.plan import Plan
    from pipeline.runner import FinishedSlots

    config = write_config(tmp_path / "run.yaml", small_corpus, STAGES, plugins=["helpers.plugin_stages"])
    InProcessExecutor(load_config(str(config)), progress=False).run()
    plan = Plan(load_config(str(config)))
    keys = {p.parts[-3]: p.parts[-2] for p in (tmp_path / "store" / "tally").rglob("_COMPLETE.json")}
    slots = FinishedSlots(plan, plan.graph.by_name["tally"], keys)
    assert len(slots) == 3 and sorted(slots) == sorted(keys) and "nope" not in slots
    video_id = sorted(keys)[0]
    one = slots[video_id]
    assert isinstance(one, ArtifactDir) and one.path.endswith(f"tally/{video_id}/{keys[video_id]}")
    assert one.sizes(), "the slot's finished outputs are there to read"
