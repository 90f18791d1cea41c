"""feasibility: can a Franka Panda execute the object trajectory? (retarget, kinematic and dynamic checks)

Retargeting ``T_base_eef(t) = T_base_cam T_cam_obj(t) inv(T_eef_obj)`` with the camera placement
and grasp offset chosen automatically (``workers.robot.retarget``) unless given in the config; the
trajectory is anchor's ``world_trajectory.parquet`` (the first camera's frame, so a moving camera's
own motion is removed).

Kinematic check (MuJoCo, robosuite's Panda with its gripper and the Lift table): damped least-squares
IK per frame warm-started from the previous one; per frame the position / orientation residual,
joint-limit margin, manipulability sqrt(det(J J^T)), self and table collision; joint velocities and
accelerations at the robot's frame times against the Panda's published limits. Dynamic check: the
targets streamed to robosuite's OSC_POSE controller at ``control_hz`` along the robot's timing,
headless; per-frame tracking error.

Human motion is often faster than the Panda's joints allow, so the joint path is retimed
(``workers.robot.retiming``, toppra): the robot keeps the demonstration's pace (slowed by
``time_scale``) where its limits allow and slows down where they do not; ``robot.parquet``'s
``timestamp_s`` is robot time from 0, and ``retimed`` in the verdict says the robot had to slow down.
``retime: false`` keeps the demonstration's timing and fails on the limits it breaks.

Outputs: ``robot.parquet`` (per frame) and ``feasibility.json``: ``passed``, ``reasons`` (e.g.
"unreachable at frames 120-139", "joint 4 velocity 3.10 rad/s > 2.61 at frame 57"), the chosen
``T_base_cam`` / ``T_eef_obj`` and scale, the grasp search's scores, and summary numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.artifact import Artifact
from pipeline.stage import Resources, Stage, StageError, StageParams, VideoContext
from stages.anchor import WORLD
from workers.formats import ROBOT_SCHEMA, FeasibilityVerdict, column_array
from workers.robot.feasibility import FeasibilityParams

ROBOT = Artifact("feasibility", "robot.parquet", ROBOT_SCHEMA)
VERDICT = Artifact("feasibility", "feasibility.json", FeasibilityVerdict)


class FeasibilityStageParams(StageParams, FeasibilityParams):
    """The stage's config section: ``workers.robot.feasibility.FeasibilityParams``."""


def check_increasing(video_id: str, frames: np.ndarray, timestamps: np.ndarray) -> None:
    """Retiming and the joint rates need frame times that increase; say where they do not."""
    steps = np.diff(np.asarray(timestamps, np.float64))
    if not (np.isfinite(steps).all() and (steps > 0).all()):
        row = int(np.flatnonzero(~(steps > 0))[0]) + 1
        raise StageError(
            "bad_timestamps",
            f"{video_id}: the trajectory's timestamp_s does not increase at frame {int(frames[row])} "
            f"({timestamps[row - 1]!r} then {timestamps[row]!r}); the frame times come from decode "
            "(the video's presentation times): re-encode the video or fix its timestamps, then rerun",
        )


class Feasibility(Stage):
    name = "feasibility"
    version = "5"
    inputs = (WORLD,)
    outputs = (ROBOT, VERDICT)
    Params = FeasibilityStageParams
    resources = Resources(num_cpus=1.0)
    params: FeasibilityStageParams

    def setup(self) -> None:
        from workers.robot.panda import PandaKinematics

        self.envs: dict[float, Any] = {}
        self.kinematics = PandaKinematics.from_env(self.env_for(self.params.control_hz))

    def env_for(self, control_hz: float) -> Any:
        """The robosuite scene whose control rate is ``control_hz`` (one per worker, reused across videos)."""
        from workers.robot.panda import make_env

        key = round(float(control_hz), 3)
        if key not in self.envs:
            self.envs[key] = make_env(control_freq=key)
        return self.envs[key]

    def teardown(self) -> None:
        for env in getattr(self, "envs", {}).values():
            env.close()

    def process(self, ctx: VideoContext) -> None:
        from workers.geometry.rotations import quat_to_matrix
        from workers.robot.feasibility import assess

        table = ctx.inputs.read_table(WORLD)
        if len(table) < 2:
            raise StageError("too_short", f"the trajectory has {len(table)} frames; feasibility needs at least 2")
        frames, timestamps = table.column("frame_index").to_numpy(), table.column("timestamp_s").to_numpy()
        check_increasing(ctx.video.video_id, frames, timestamps)
        robot, verdict = assess(
            self.kinematics,
            self.env_for,
            frames,
            timestamps,
            quat_to_matrix(column_array(table, "quat_xyzw", (4,))),
            column_array(table, "t_xyz_m", (3,)),
            self.params,
        )
        ctx.output.write_table(ROBOT, robot)
        ctx.output.write_json(VERDICT, verdict)
        ctx.frames = len(table)
        ctx.verdict = ("retimed" if verdict.retimed else "passed") if verdict.passed else "not feasible"
