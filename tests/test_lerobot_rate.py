"""Episodes on the dataset's time base: dataset time is frame_index / fps, so frames whose times are not
k / fps (variable frame rate, or another rate) are resampled, never silently re-timed."""

from __future__ import annotations

import numpy as np

from stages.lerobot import at_rate, resample_indices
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
