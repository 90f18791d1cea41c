"""Episodes on the dataset's time base: dataset time is frame_index / fps, so frames whose times are not
k / fps (variable frame rate, or another rate) are resampled, never silently re-timed. Videos whose pose is not
confident enough are skipped with the reason, or cut to their longest confident run."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from stages.lerobot import at_rate, confidence_verdict, cut, resample_indices
from workers.compose.confidence import longest_run
from workers.export.lerobot import Episode


def test_a_clip_at_the_dataset_rate_is_kept_frame_for_frame():
    assert resample_indices(np.arange(12) / 24.0, 24).tolist() == list(range(12))


def test_a_faster_or_variable_rate_clip_is_resampled_to_the_right_times():
    thirty = np.arange(31) / 30.0  # one second at 30 fps into a 24-fps dataset
    picks = resample_indices(thirty, 24)
    assert len(picks) == 25 and np.abs(thirty[picks] - np.arange(25) / 24.0).max() <= 0.5 / 30.0 + 1e-9
    variable = np.array([0, 1, 2, 4, 5, 5.5, 6, 7]) / 24.0
    error = np.abs(variable[resample_indices(variable, 24)] * 24 - np.arange(8))
    assert error.max() <= 1.0 + 1e-9 and (error[[0, 1, 2, 4, 6, 7]] < 1e-9).all(), "off only inside the 2-frame gap"


def test_the_episode_is_resampled_whole_and_its_action_is_the_next_state():
    times = np.array([0, 1, 2, 4, 5, 6]) / 24.0
    state = np.arange(6, dtype=float)[:, None] * [1.0, 10.0]
    episode = Episode(
        task="t",
        vectors={"observation.state": state},
        frames=lambda: [],
        source={"video_id": "v", "passed": True, "timestamps": times, "frames": None},
    )
    out = at_rate(episode, 24, (8, 8))
    assert out.source["resampled"] and out.length == 7
    assert out.vectors["observation.state"][:, 0].tolist() == [0, 1, 2, 2, 3, 4, 5]
    assert np.array_equal(out.vectors["action"][:-1], out.vectors["observation.state"][1:])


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


def test_a_cut_episode_starts_its_frames_and_times_at_the_cut():
    times = np.arange(8) / 24.0
    frames = type("Frames", (), {"__len__": lambda self: 8, "image": lambda self, k: np.full((4, 4, 3), k, np.uint8)})()
    episode = Episode(
        task="t",
        vectors={"observation.state": np.arange(8, dtype=float)[:, None]},
        frames=lambda: [],
        source={"video_id": "v", "passed": True, "timestamps": times, "frames": frames},
    )
    out = at_rate(cut(episode, 4, 7), 24, (4, 4))
    assert out.length == 3 and out.vectors["observation.state"][:, 0].tolist() == [4, 5, 6]
    assert [int(image[0, 0, 0]) for image in out.frames()] == [4, 5, 6], "the video frames follow the cut"
    assert out.source["first_frame"] == 4 and not out.source["resampled"]
