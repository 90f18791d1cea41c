"""Episodes on robot time: dataset time is frame_index / fps, each robot step replays the video frame nearest
its demonstration time, so a variable-frame-rate or faster clip is never silently re-timed. Videos whose pose
is not confident enough are skipped with the reason, or cut to their longest confident run."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from pipeline.artifact import ArtifactDir
from pipeline.store import Store
from pipeline.summary import SHOWN_FAILURES
from stages.lerobot import EXPORT_VIDEOS, ExportLedger, confidence_verdict, export_verdict
from stages.robot_view import nearest_frames
from workers.compose.confidence import longest_run


def test_steps_at_the_video_rate_replay_it_frame_for_frame():
    times = np.arange(12) / 24.0
    assert nearest_frames(times, times).tolist() == list(range(12))


def test_a_faster_or_variable_rate_clip_is_replayed_at_its_true_times():
    thirty = np.arange(31) / 30.0  # one second at 30 fps replayed by 24 steps a second
    rows = nearest_frames(thirty, np.arange(25) / 24.0)
    assert len(rows) == 25 and np.abs(thirty[rows] - np.arange(25) / 24.0).max() <= 0.5 / 30.0 + 1e-9
    variable = np.array([0, 1, 2, 4, 5, 5.5, 6, 7]) / 24.0
    error = np.abs(variable[nearest_frames(variable, np.arange(8) / 24.0)] * 24 - np.arange(8))
    assert error.max() <= 1.0 + 1e-9 and (error[[0, 1, 2, 4, 6, 7]] < 1e-9).all(), "off only inside the 2-frame gap"
    assert nearest_frames(variable, np.array([0.5 / 24.0])).tolist() == [0], "a tie goes to the earlier frame"


def confidence_table(confidence: list[float], cues: list[str]) -> pa.Table:
    return pa.table({"confidence": pa.array(confidence, pa.float64()), "confidence_cue": pa.array(cues)})


def test_videos_short_of_confident_frames_are_skipped_naming_the_cause_and_cuts_keep_the_longest_run():
    values = [0.9, 0.8, 0.3, 0.2, 0.7, 0.6, 0.6, 0.1]
    cues = ["", "drift", "mask lost", "mask lost", "drift", "drift", "drift", "anchor rejected"]
    _, share, why = confidence_verdict(confidence_table(values, cues), 0.7)
    assert share == 5 / 8 and why is not None
    assert why == "confidence: 62% of frames confident, below min_confident_share 70% (most doubtful frames: mask lost)"
    assert confidence_verdict(confidence_table(values, cues), 0.6)[2] is None
    assert longest_run(np.array(values)) == (4, 7) and longest_run(np.zeros(3)) == (0, 0)


def test_the_export_verdict_names_the_first_skipped_videos_and_counts_the_rest():
    assert export_verdict(3, 0, []) == "3 of 3 videos exported"
    assert export_verdict(1, 2, ["b", "a"]) == "1 of 3 videos exported, skipped a, b"
    many = export_verdict(5, 20, [f"v{i:03d}" for i in range(20, 0, -1)])
    assert many == "5 of 25 videos exported, skipped v001, v002, v003, v004, v005, v006, v007, v008 and 12 more"
    assert export_verdict(5, 2000, [f"v{i:03d}" for i in range(1, 51)]).endswith("v008 and 1992 more")


def test_the_export_ledger_writes_a_row_per_video_and_keeps_only_counts_and_the_first_skipped(tmp_path):
    store = Store(str(tmp_path / "store"))
    out = ArtifactDir(store, str(tmp_path / "store" / "lerobot"), "lerobot", (EXPORT_VIDEOS,))
    store.ensure_dir(out.path)
    with out.table_writer(EXPORT_VIDEOS, group_rows=16) as writer:
        ledger = ExportLedger(writer)
        for k in range(80):
            if k % 20 == 0:
                ledger.export(f"v{k:03d}", passed=True, confident_share=0.9, first_frame=0, length=12, task="pour")
            else:
                ledger.skip(f"v{k:03d}", f"feasibility failed: {k}", passed=False)
    assert (ledger.exported, ledger.skipped, len(ledger.skipped_first)) == (4, 76, SHOWN_FAILURES)
    assert next(iter(ledger.skipped_first.items())) == ("v001", "feasibility failed: 1")
    rows = out.read_table(EXPORT_VIDEOS).to_pylist()
    assert [row["video_id"] for row in rows] == [f"v{k:03d}" for k in range(80)]
    assert [row["episode_index"] for row in rows if row["skipped"] is None] == [0, 1, 2, 3]
    assert rows[79]["skipped"] == "feasibility failed: 79" and rows[79]["episode_index"] is None


def test_publishing_an_export_with_more_skipped_videos_than_it_names_counts_the_rest(tmp_path):
    """export.json keeps the first 50 skipped videos: publishing names those and says how many more the ledger
    lists (here the export that exported nothing, which is refused with them)."""
    import pytest

    from pipeline.stage import PublishContext, PublishError
    from stages.lerobot import EXPORT, LeRobot, LeRobotParams
    from workers.formats import ExportRecord

    store = Store(str(tmp_path / "store"))
    corpus = ArtifactDir(store, str(tmp_path / "store" / "lerobot"), "lerobot", (EXPORT,))
    store.ensure_dir(corpus.path)
    first = {f"v{k:03d}": "feasibility failed" for k in range(SHOWN_FAILURES)}
    corpus.write_json(EXPORT, ExportRecord(exported=0, skipped=80, skipped_first=first, total_frames=0, fps=None))
    context = PublishContext(staging=str(tmp_path / "out"), config_path="", store_uri=store.uri, corpus=corpus)
    with pytest.raises(PublishError) as refused:
        LeRobot(LeRobotParams()).publish(context)
    message = str(refused.value)
    assert "v000: feasibility failed" in message and f"v{SHOWN_FAILURES - 1:03d}: feasibility" in message
    assert "and 30 more skipped videos (the stage's export_videos.parquet lists every one)" in message
    assert "include_failed=true" in message
