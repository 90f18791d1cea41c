"""lerobot: the corpus as a LeRobot v3.0 dataset (a corpus-level stage; ``compose export lerobot``).

One episode per video whose feasibility check passed (``include_failed`` adds the others). Per frame:
``observation.state`` = end-effector pose in the robot base frame (position m, quaternion xyzw) and
the gripper command (1 closed, -1 open) by default, or the 7 joint positions and the gripper with
``state: joints``; ``action[t]`` = ``observation.state[t + 1]`` (the commanded target of the next
step; the last frame holds). Only the robot's state is an ``observation.*`` vector: lerobot's
policies take every ``observation.*`` vector as robot state, and a robot cannot supply the human
video's cues. Those go under ``source.*`` (which policies leave alone): ``source.object_pose``
(T_cam_obj: position m, quaternion xyzw), ``source.hand_joints`` (21 x 3 camera metres, NaN without a
hand), ``source.hand_detected`` and ``source.pose_confidence`` (the anchor's per-frame confidence,
0..1: how far the object pose can be trusted). Quaternions keep one sign along an episode (the sign
that makes consecutive ones agree), so a smooth turn is a smooth curve. The source frames are
``observation.images.<camera>`` (H.264, letterboxed to ``image_size``). The task string is the
video's prompt. ``min_confident_share`` skips videos with too few confident frames (naming what
drives their error); ``cut_to_confident`` exports each video's longest confident run only.

Outputs: ``dataset/`` (the dataset tree, see ``workers.export.lerobot``) and ``export.json``
(``ExportRecord``: exported and skipped videos, with the reasons). Publishing copies the dataset
out of the store and validates it against its own metadata before it is committed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline.artifact import Artifact
from pipeline.stage import CorpusContext, PublishContext, PublishError, Resources, Stage, StageParams
from pipeline.summary import plural
from stages.anchor import FINAL
from stages.decode import FRAMES, VIDEO, read_frames
from stages.feasibility import ROBOT, VERDICT
from stages.hands import HANDS, read_hands
from stages.mask import MASKS, read_masks
from workers.export.lerobot import Episode
from workers.formats import EpisodeRecord, ExportRecord, FeasibilityVerdict, column_array
from workers.geometry.hand import NUM_JOINTS
from workers.geometry.rotations import continuous_quaternions
from workers.tracks import Frames

DATASET = Artifact("lerobot", "dataset/")
EXPORT = Artifact("lerobot", "export.json", ExportRecord)
NAMES_POSE = ["x", "y", "z", "qx", "qy", "qz", "qw"]


class LeRobotParams(StageParams):
    include_failed: bool = Field(False, description="also export videos whose feasibility check failed")
    state: Literal["eef_pose", "joints"] = Field("eef_pose", description="what observation.state and action hold")
    camera: str = Field("front", description="camera name: the video feature is observation.images.<camera>")
    image_size: tuple[int, int] = Field((320, 240), description="exported frame size (width, height), letterboxed")
    default_task: str = Field("manipulate the object", description="task string of videos without a prompt")
    min_confident_share: float = Field(
        0.0, ge=0, le=1, description="skip a video with a smaller share of confident frames (anchor confidence >= 0.5)"
    )
    cut_to_confident: bool = Field(False, description="export only each video's longest run of confident frames")
    robot_type: str = "panda"


def letterbox(image: np.ndarray, width: int, height: int) -> np.ndarray:
    import cv2

    scale = min(width / image.shape[1], height / image.shape[0])
    w, h = max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale))
    out = np.zeros((height, width, 3), np.uint8)
    x, y = (width - w) // 2, (height - h) // 2
    out[y : y + h, x : x + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return out


def export_frames(
    frames: Frames, width: int, height: int, picks: np.ndarray | None = None
) -> Callable[[], list[np.ndarray]]:
    """A loader of the video's frames (``picks`` of them) letterboxed to the export size, run at writing."""
    return lambda: [
        letterbox(frames.image(int(k)), width, height) for k in (range(len(frames)) if picks is None else picks)
    ]


def resample_indices(timestamps: np.ndarray, fps: int) -> np.ndarray:
    """For each tick k / fps from the first frame's time to the last's, the frame nearest it: the identity for a
    clip at ``fps``; for variable frame rate (or another rate) the frames that put each one at its true time."""
    times = np.asarray(timestamps, np.float64)
    ticks = times[0] + np.arange(int(np.floor((times[-1] - times[0]) * fps + 0.5)) + 1) / fps
    right = np.clip(np.searchsorted(times, ticks), 1, len(times) - 1)
    earlier = ticks - times[right - 1] <= times[right] - ticks + 1e-9  # a tie goes to the earlier frame
    picks: np.ndarray = np.where(earlier, right - 1, right)
    return picks


def at_rate(episode: Episode, fps: int, image_size: tuple[int, int]) -> Episode:
    """The episode on the dataset's time base (dataset time is frame_index / fps): resampled to ``fps`` when its
    frame times are not already k / fps, and with ``action[t] = observation.state[t + 1]``."""
    from dataclasses import replace

    timestamps = episode.source["timestamps"]
    picks = resample_indices(timestamps, fps) if len(timestamps) > 1 else np.arange(len(timestamps))
    resampled = len(picks) != len(timestamps) or bool((picks != np.arange(len(timestamps))).any())
    vectors = {name: values[picks] for name, values in episode.vectors.items()}
    state = vectors["observation.state"]
    vectors["action"] = np.vstack([state[1:], state[-1:]])
    frames = episode.source["frames"]
    first = int(episode.source.get("first_frame", 0))
    source = {k: v for k, v in episode.source.items() if k not in ("timestamps", "frames")} | {"resampled": resampled}
    return replace(episode, vectors=vectors, frames=export_frames(frames, *image_size, picks + first), source=source)


def cut(episode: Episode, start: int, stop: int) -> Episode:
    """The episode's frames [start, stop) only (its source frames are picked from ``start`` on)."""
    from dataclasses import replace

    vectors = {name: values[start:stop] for name, values in episode.vectors.items()}
    source = episode.source | {"timestamps": episode.source["timestamps"][start:stop], "first_frame": start}
    return replace(episode, vectors=vectors, source=source)


def confidence_verdict(trajectory: pa.Table, min_share: float) -> tuple[np.ndarray, float, str | None]:
    """(per-frame confidence, share of confident frames, why the video falls short of ``min_share`` or None)."""
    from workers.compose.confidence import doubtful_causes, summarise

    confidence = trajectory.column("confidence").to_numpy()
    share, _ = summarise(confidence)
    if share >= min_share:
        return confidence, share, None
    causes = doubtful_causes(confidence, trajectory.column("confidence_cue").to_pylist())
    cause = f" (most doubtful frames: {next(iter(causes))})" if causes else ""
    why = f"confidence: {share:.0%} of frames confident, below min_confident_share {min_share:.0%}{cause}"
    return confidence, share, why


class LeRobot(Stage):
    name = "lerobot"
    version = "4"
    scope = "corpus"
    inputs = (FRAMES, VIDEO, MASKS, HANDS, FINAL, ROBOT, VERDICT)
    outputs = (DATASET, EXPORT)
    Params = LeRobotParams
    resources = Resources(num_cpus=1.0)
    params: LeRobotParams

    def process_corpus(self, ctx: CorpusContext) -> None:
        from workers.compose.confidence import longest_run
        from workers.export.gripper import gripper_command, holding
        from workers.export.lerobot import FeatureSpec, write_lerobot

        p = self.params
        exported: list[str] = []
        skipped: dict[str, str] = {}
        episodes: list[Episode] = []
        rates = []
        for video in sorted(ctx.videos, key=lambda v: v.video_id):
            vid = video.video_id
            if missing := ctx.missing(vid):
                skipped[vid] = f"no finished {', '.join(missing)} output"
                continue
            inputs = ctx.inputs(vid)
            verdict = inputs.read_json(VERDICT, FeasibilityVerdict)
            if not verdict.passed and not p.include_failed:
                skipped[vid] = "feasibility failed: " + "; ".join(verdict.reasons)
                continue
            robot = inputs.read_table(ROBOT)
            trajectory = inputs.read_table(FINAL)
            confidence, share, short = confidence_verdict(trajectory, p.min_confident_share)
            if short:
                skipped[vid] = short
                continue
            keep = longest_run(confidence) if p.cut_to_confident else (0, len(trajectory))
            if keep[1] - keep[0] < 2:
                skipped[vid] = "confidence: no two consecutive confident frames to cut to"
                continue
            hands = read_hands(inputs)
            joints_px = np.nan_to_num(hands.joints_px)
            gripper = gripper_command(holding(read_masks(inputs).masks, joints_px, hands.detected))[:, None]
            if p.state == "joints":
                state = np.hstack([column_array(robot, "joint_pos_rad", (7,)), gripper])
            else:
                eef_quat = continuous_quaternions(column_array(robot, "eef_quat_xyzw", (4,)))
                state = np.hstack([column_array(robot, "eef_t_xyz_m", (3,)), eef_quat, gripper])
            object_pose = np.hstack(
                [
                    column_array(trajectory, "t_xyz_m", (3,)),
                    continuous_quaternions(column_array(trajectory, "quat_xyzw", (4,))),
                ]
            )
            joints = np.where(hands.detected[:, None, None], hands.joints_cam, np.nan).reshape(len(hands), -1)
            timestamps = trajectory.column("timestamp_s").to_numpy()
            if len(timestamps) > 1:
                rates.append(1.0 / float(np.median(np.diff(timestamps))))
            prompt = inputs.read_table(VIDEO, columns=["prompt"]).column("prompt")[0].as_py()
            episodes.append(
                Episode(
                    task=prompt or p.default_task,
                    vectors={
                        "observation.state": state,
                        "source.object_pose": object_pose,
                        "source.hand_joints": joints,
                        "source.hand_detected": hands.detected.astype(np.float32)[:, None],
                        "source.pose_confidence": confidence.astype(np.float32)[:, None],
                    },
                    frames=lambda: [],
                    source={
                        "video_id": vid,
                        "passed": verdict.passed,
                        "timestamps": timestamps,
                        "frames": read_frames(inputs),
                        "confident_share": share,
                    },
                )
            )
            if keep != (0, len(trajectory)):
                episodes[-1] = cut(episodes[-1], *keep)
            exported.append(vid)
        fps = int(round(float(np.median(rates)))) if rates else 30
        episodes = [at_rate(e, fps, p.image_size) for e in episodes]
        state_names = (
            [f"joint{k}" for k in range(1, 8)] + ["gripper"] if p.state == "joints" else NAMES_POSE + ["gripper"]
        )
        features = {
            "observation.state": FeatureSpec(state_names),
            "action": FeatureSpec(state_names),
            "source.object_pose": FeatureSpec(NAMES_POSE),
            "source.hand_joints": FeatureSpec([f"j{j}_{a}" for j in range(NUM_JOINTS) for a in "xyz"]),
            "source.hand_detected": FeatureSpec(["detected"]),
            "source.pose_confidence": FeatureSpec(["confidence"]),
        }
        info = None
        if episodes:
            info = write_lerobot(
                lambda path, data: ctx.output.write_bytes(DATASET, data, member=path),
                episodes,
                features,
                fps,
                p.camera,
                p.image_size,
                p.robot_type,
            )
        ctx.output.write_json(
            EXPORT,
            ExportRecord(
                exported=exported,
                skipped=skipped,
                total_frames=info["total_frames"] if info else 0,
                fps=info["fps"] if info else None,
                episodes=[
                    EpisodeRecord(
                        episode_index=k,
                        video_id=e.source["video_id"],
                        passed=e.source["passed"],
                        resampled=e.source["resampled"],
                        confident_share=round(e.source["confident_share"], 4),
                        first_frame=int(e.source.get("first_frame", 0)),
                        task=e.task,
                        length=e.length,
                    )
                    for k, e in enumerate(episodes)
                ],
            ),
        )
        ctx.frames = info["total_frames"] if info else 0
        ctx.verdict = f"{len(exported)} of {plural(len(exported) + len(skipped), 'video')} exported" + (
            f", skipped {', '.join(sorted(skipped))}" if skipped else ""
        )

    def publish(self, ctx: PublishContext) -> list[str]:
        from workers.export.lerobot import validate_lerobot

        assert ctx.corpus is not None
        record = ctx.corpus.read_json(EXPORT, ExportRecord)
        if not record.exported:
            reasons = "; ".join(f"{k}: {v}" for k, v in sorted(record.skipped.items()))
            raise PublishError(
                f"no video passed the feasibility check, nothing to export ({reasons}); "
                "--set include_failed=true exports them anyway"
            )
        ctx.corpus.download(DATASET, ctx.staging)
        try:
            validate_lerobot(ctx.staging)
        except ValueError as exc:
            raise PublishError(f"the written dataset failed validation, nothing was published: {exc}") from exc
        lines = [f"skipped {video_id}: {reason}" for video_id, reason in sorted(record.skipped.items())]
        return lines + [
            f"{plural(len(record.exported), 'episode')}, {plural(record.total_frames, 'frame')} at {record.fps} fps"
        ]
