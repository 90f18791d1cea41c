"""Per-frame flags and per-video reasons of the kinematic and dynamic checks."""

from __future__ import annotations

import numpy as np


def frame_runs(frames: np.ndarray, flagged: np.ndarray) -> list[tuple[int, int]]:
    """Runs of consecutive flagged rows, as (first, last) frame numbers."""
    runs: list[tuple[int, int]] = []
    last_row = -2
    for row in np.flatnonzero(flagged):
        if row == last_row + 1:
            runs[-1] = (runs[-1][0], int(frames[row]))
        else:
            runs.append((int(frames[row]), int(frames[row])))
        last_row = row
    return runs


def describe_runs(label: str, frames: np.ndarray, flagged: np.ndarray) -> list[str]:
    out = []
    for first, last in frame_runs(frames, flagged):
        out.append(f"{label} at frame {first}" if first == last else f"{label} at frames {first}-{last}")
    return out


def joint_rates(q: np.ndarray, timestamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint velocities (T, 7) and accelerations (T, 7) by finite differences at the frame times."""
    count = len(q)
    velocity = np.zeros_like(q)
    acceleration = np.zeros_like(q)
    if count >= 2:
        dt = np.diff(timestamps)[:, None]
        v = np.diff(q, axis=0) / dt
        velocity[1:] = v
        if count >= 3:
            acceleration[2:] = np.diff(v, axis=0) / ((dt[1:] + dt[:-1]) / 2)
    return velocity, acceleration


def limit_reasons(kind: str, unit: str, values: np.ndarray, limits: np.ndarray, frames: np.ndarray) -> list[str]:
    """One reason per joint that exceeds its limit, at its worst frame."""
    out = []
    ratio = np.abs(values) / limits
    for joint in range(values.shape[1]):
        worst = int(np.argmax(ratio[:, joint]))
        if ratio[worst, joint] > 1.0:
            out.append(
                f"joint {joint + 1} {kind} {abs(values[worst, joint]):.2f} {unit} > {limits[joint]:.2f} "
                f"at frame {int(frames[worst])}"
            )
    return out
