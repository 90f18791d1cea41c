"""Retiming a joint path to the Panda's limits: a human turns an object faster than a Panda's joints
allow, so the robot executes the same path more slowly where it must, instead of rejecting it.

The path is the cubic spline through the IK solutions, parameterised by demonstration time ``s``
(so between frames it follows the human's timing). toppra's time-optimal path parameterisation
(TOPP-RA, Pham and Pham 2018) then finds the fastest ``s(t)`` within the joint velocity and
acceleration limits, under one more constraint: ``ds/dt <= 1 / time_scale``, i.e. never faster than
the demonstration played ``time_scale`` times slower. Where the human moves slowly enough the
robot keeps the human's timing; elsewhere it slows down exactly as much as the limits require. The
robot starts and ends at rest. The result is the robot time of every frame.
"""

from __future__ import annotations

import numpy as np

SAFETY = 0.95
"""Share of each limit the retimed path may use: the constraints hold at the frames (toppra's
collocation points), and finite differences between frames see a little more than that."""


SUBDIVISIONS = 8
"""Grid points per frame interval: the limits are enforced there, so the spline's fastest point
between two frames is covered too."""


class RetimingError(RuntimeError):
    """toppra found no parameterisation (numerically: the path is not differentiable enough)."""


def retime(
    q: np.ndarray,
    timestamps: np.ndarray,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray,
    time_scale: float = 1.0,
    least_steps_s: np.ndarray | None = None,
) -> np.ndarray:
    """Robot times (T,), from 0, of the frames of joint path ``q`` (T, dof) demonstrated at ``timestamps`` (T,).

    ``time_scale`` is the least slowdown: 1 keeps the human's pace where the limits allow it.
    ``least_steps_s`` (T - 1,), when given, is the least robot time of each frame interval instead
    (slower stretches where something other than the joint limits, e.g. tracking, needs them).
    """
    import toppra
    import toppra.algorithm
    import toppra.constraint

    s = np.asarray(timestamps, np.float64) - float(timestamps[0])
    if len(s) < 2 or not (np.diff(s) > 0).all():
        raise ValueError("retiming needs at least two frames with increasing timestamps")
    steps = time_scale * np.diff(s) if least_steps_s is None else np.asarray(least_steps_s, np.float64)
    # The least robot time as one more coordinate of the path, at most as fast as the clock: it caps the pace.
    pace = np.r_[0.0, np.cumsum(steps)]
    waypoints = np.hstack([np.asarray(q, np.float64), pace[:, None]])
    velocity = np.r_[SAFETY * np.asarray(velocity_limits, np.float64), 1.0]
    acceleration = np.r_[SAFETY * np.asarray(acceleration_limits, np.float64), 1e9]
    path = toppra.SplineInterpolator(s, waypoints)
    grid = np.r_[(s[:-1, None] + np.diff(s)[:, None] * np.arange(SUBDIVISIONS) / SUBDIVISIONS).ravel(), s[-1]]
    limits = [
        toppra.constraint.JointVelocityConstraint(velocity),
        toppra.constraint.JointAccelerationConstraint(acceleration),
    ]
    instance = toppra.algorithm.TOPPRA(
        limits,
        path,
        gridpoints=grid,
        parametrizer="ParametrizeConstAccel",
    )
    _, path_rate, _ = instance.compute_parameterization(0.0, 0.0)
    if path_rate is None or not np.isfinite(path_rate).all():
        raise RetimingError("toppra found no time parameterisation of the joint path within the Panda's limits")
    mean_rate = (path_rate[:-1] + path_rate[1:]) / 2.0
    grid_times = np.r_[0.0, np.cumsum(np.diff(grid) / np.maximum(mean_rate, 1e-12))]  # constant path acceleration
    times: np.ndarray = grid_times[::SUBDIVISIONS]
    return times
