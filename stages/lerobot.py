"""lerobot: the corpus as a LeRobot v3.0 dataset (a corpus-level stage; ``compose export lerobot``).

One episode per video whose feasibility check passed (``include_failed`` adds the others), on robot time:
its frames are ``robot_view``'s steps k / fps along the retimed path, so the episode plays at the pace the
robot can execute, not the video's. Per frame: ``observation.state`` = end-effector pose in the robot
base frame (position m, quaternion xyzw) and the gripper command (1 closed, -1 open) by default, or the
7 joint positions and the gripper with ``state: joints``; ``action[t]`` = ``observation.state[t + 1]``
(the commanded target of the next step; the last frame holds); ``observation.images.robot`` = the
rendered robot camera view. Only the robot's own state and camera are ``observation.*`` features:
lerobot's policies take every ``observation.*`` vector as robot state and every video feature as an
image input, and a robot supplies neither the human video nor its cues. The cues go under ``source.*``
(which policies leave alone), from the video frame each step replays: ``source.object_pose``
(T_cam_obj: position m, quaternion xyzw), ``source.hand_joints`` (21 x 3 camera metres, NaN without a
hand), ``source.hand_detected`` and ``source.pose_confidence`` (the anchor's per-frame confidence, 0..1:
how far the object pose can be trusted). The human video itself is written beside the features
(``source/video/episode_XXXXXX.mp4``, letterboxed to ``image_size``, frame k the video frame step k
replays; ``source_video: false`` leaves it out). Quaternions keep one sign along an episode (the sign
that makes consecutive ones agree), so a smooth turn is a smooth curve. The task string is the video's
prompt. ``min_confident_share`` skips videos with too few confident frames (naming what drives their
error); ``cut_to_confident`` exports only the steps that replay each video's longest confident run.
``meta/info.json`` also holds ``cameras``: the robot camera's name, size, rate, intrinsics and
``T_base_cam`` (``RobotCamera``; the ``placement`` camera, which follows each video's viewpoint, has
each episode's intrinsics and pose in its ``meta/episodes`` row).

Outputs: ``dataset/`` (the dataset tree, see ``workers.export.lerobot``), ``export_videos.parquet``
(a row per video: its episode or why it was skipped, written as the export goes) and ``export.json``
(``ExportRecord``: the counts and the first skipped videos with the reasons). Publishing copies the dataset
out of the store and validates it against its own metadata before it is committed.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from typing import Any, Literal

import numpy as np
import pyarrow as pa
from pydantic import Field

from pipeline import progress
from pipeline.artifact import Artifact, CheckedTableWriter
from pipeline.stage import (
    CorpusContext,
    Inputs,
    PublishContext,
    PublishError,
    Resources,
    Stage,
    StageError,
    StageParams,
)
from pipeline.summary import SHOWN_FAILURES, SHOWN_VIDEOS, plural
from stages.anchor import FINAL
from stages.decode import FRAMES, VIDEO, read_frames
from stages.feasibility import VERDICT
from stages.hands import HANDS, read_hands
from stages.robot_view import ROBOT_VIEW, ROBOT_VIEW_INFO
from workers.export.lerobot import Episode, Frames
from workers.formats import (
    EXPORT_VIDEOS_SCHEMA,
    ROBOT_VIEW_SCHEMA,
    ExportRecord,
    FeasibilityVerdict,
    RobotViewInfo,
    column_array,
)
from workers.geometry.hand import NUM_JOINTS
from workers.geometry.rotations import continuous_quaternions
from workers.tracks import Frames as VideoFrames

DATASET = Artifact("lerobot", "dataset/")
EXPORT = Artifact("lerobot", "export.json", ExportRecord)
EXPORT_VIDEOS = Artifact("lerobot", "export_videos.parquet", EXPORT_VIDEOS_SCHEMA)
NAMES_POSE = ["x", "y", "z", "qx", "qy", "qz", "qw"]
IMAGE_KEY = "observation.images.robot"
SOURCE_VIDEO = "video"


class LeRobotParams(StageParams):
    include_failed: bool = Field(False, description="also export videos whose feasibility check failed")
    state: Literal["eef_pose", "joints"] = Field("eef_pose", description="what observation.state and action hold")
    image_size: tuple[int, int] = Field((320, 240), description="exported frame size (width, height), letterboxed")
    source_video: bool = Field(True, description="write the human video beside the features (source/video/)")
    video_codec: Literal["av1", "h264"] = Field(
        "av1", description="the videos' codec: av1 (SVT-AV1, as lerobot's own writer) or h264"
    )
    default_task: str = Field("manipulate the object", description="task string of videos without a prompt")
    min_confident_share: float = Field(
        0.0, ge=0, le=1, description="skip a video with a smaller share of confident frames (anchor confidence >= 0.5)"
    )
    cut_to_confident: bool = Field(False, description="export only each video's longest run of confident frames")
    robot_type: str = Field("panda", description="info.json's robot_type")


def letterbox(image: np.ndarray, width: int, height: int) -> np.ndarray:
    import cv2

    scale = min(width / image.shape[1], height / image.shape[0])
    w, h = max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale))
    out = np.zeros((height, width, 3), np.uint8)
    x, y = (width - w) // 2, (height - h) // 2
    out[y : y + h, x : x + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return out


def rendered(inputs: Inputs, steps: np.ndarray) -> Frames:
    """A loader of the robot view's images at ``steps``, read from the store when the episode is written (so
    the export holds one episode's images at a time)."""
    from workers.formats import decode_frame

    def load() -> list[np.ndarray]:
        jpegs = inputs.read_table(ROBOT_VIEW, columns=["jpeg"]).column("jpeg")
        return [decode_frame(jpegs[int(k)].as_py()) for k in steps]

    return load


def picked(frames: VideoFrames, rows: np.ndarray) -> Frames:
    """A loader of the video's frames at ``rows``."""
    return lambda: [frames.image(int(k)) for k in rows]


def letterboxed(images: Callable[[], list[np.ndarray]], width: int, height: int) -> Frames:
    """A loader of ``images`` letterboxed to the export size, run when the episode is written."""
    return lambda: [letterbox(image, width, height) for image in images()]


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


def export_verdict(exported: int, skipped: int, first_skipped: list[str]) -> str:
    """The run summary's word on the export: counts, and the first ``SHOWN_VIDEOS`` skipped videos by id
    (a verdict is a tally key, so it stays short whatever the corpus; ``export_videos.parquet`` has every
    reason)."""
    named = sorted(first_skipped)[:SHOWN_VIDEOS]
    more = f" and {skipped - len(named)} more" if skipped > len(named) else ""
    listed = f", skipped {', '.join(named)}{more}" if skipped else ""
    return f"{exported} of {plural(exported + skipped, 'video')} exported{listed}"


class ExportLedger:
    """Where each video of the export went, a row at a time (``export_videos.parquet``), with the counts and
    the first ``SHOWN_FAILURES`` skipped videos for ``export.json``: the export holds no list that grows
    with the corpus."""

    def __init__(self, writer: CheckedTableWriter):
        self.writer = writer
        self.exported = 0
        self.skipped = 0
        self.skipped_first: dict[str, str] = {}

    def skip(self, video_id: str, reason: str, **known: Any) -> None:
        self.skipped += 1
        if len(self.skipped_first) < SHOWN_FAILURES:
            self.skipped_first[video_id] = reason
        self._row(video_id=video_id, skipped=reason, **known)

    def export(self, video_id: str, **facts: Any) -> None:
        self._row(video_id=video_id, episode_index=self.exported, **facts)
        self.exported += 1

    def _row(self, **row: Any) -> None:
        self.writer.write(pa.Table.from_pylist([row], schema=EXPORT_VIDEOS_SCHEMA))


class RobotCamera:
    """The robot camera of the exported episodes, one view at a time. A fixed camera is the same for every
    episode and said once, in info.json; the ``placement`` camera's intrinsics and ``T_base_cam`` go into
    each episode's ``meta/episodes`` row (``cameras/<image key>/...``), so info.json stays the same size
    whatever the dataset's. Views that differ in camera, size or rate (or a fixed camera's pose) cannot
    share a feature: the export fails with what to rerun."""

    def __init__(self) -> None:
        self.first: RobotViewInfo | None = None

    def add(self, view: RobotViewInfo) -> dict[str, Any]:
        """The episode's camera columns for its ``meta/episodes`` row (none for a fixed camera)."""
        if self.first is None:
            self.first = view
        shared = ("camera", "width", "height", "fps")
        if any(getattr(view, k) != getattr(self.first, k) for k in shared) or (
            view.camera != "placement" and view != self.first
        ):
            raise StageError(
                "mixed_robot_views",
                "the videos' robot views differ in camera, size or rate, or a fixed camera in its pose (the config "
                "changed between their runs): rerun with --stage robot_view --force",
            )
        if view.camera != "placement":
            return {}
        pose = view.T_base_cam
        return {
            f"cameras/{IMAGE_KEY}/intrinsics": list(view.intrinsics),
            f"cameras/{IMAGE_KEY}/T_base_cam/quat_xyzw": list(pose.quat_xyzw),
            f"cameras/{IMAGE_KEY}/T_base_cam/t_xyz_m": list(pose.t_xyz_m),
        }

    def info(self) -> dict[str, Any]:
        """info.json's ``cameras`` entry: the view itself, or for the ``placement`` camera what every episode
        shares and where the rest is."""
        if self.first is None:
            return {}
        if self.first.camera != "placement":
            return {IMAGE_KEY: self.first.model_dump(mode="json")}
        shared = self.first.model_dump(mode="json", include={"camera", "width", "height", "fps"})
        columns = [f"cameras/{IMAGE_KEY}/intrinsics", f"cameras/{IMAGE_KEY}/T_base_cam/{{quat_xyzw,t_xyz_m}}"]
        return {IMAGE_KEY: {**shared, "per_episode": f"meta/episodes columns {', '.join(columns)}"}}


class LeRobot(Stage):
    name = "lerobot"
    version = "8"
    scope = "corpus"
    inputs = (FRAMES, VIDEO, HANDS, FINAL, VERDICT, ROBOT_VIEW, ROBOT_VIEW_INFO)
    outputs = (DATASET, EXPORT_VIDEOS, EXPORT)
    Params = LeRobotParams
    resources = Resources(num_cpus=1.0)
    params: LeRobotParams

    def process_corpus(self, ctx: CorpusContext) -> None:
        with ctx.output.table_writer(EXPORT_VIDEOS) as writer:
            ledger = ExportLedger(writer)
            info = self.write_dataset(ctx, ledger)
        ctx.output.write_json(
            EXPORT,
            ExportRecord(
                exported=ledger.exported,
                skipped=ledger.skipped,
                skipped_first=ledger.skipped_first,
                total_frames=info["total_frames"] if info else 0,
                fps=info["fps"] if info else None,
            ),
        )
        ctx.frames = info["total_frames"] if info else 0
        ctx.verdict = export_verdict(ledger.exported, ledger.skipped, list(ledger.skipped_first))

    def write_dataset(self, ctx: CorpusContext, ledger: ExportLedger) -> dict[str, Any] | None:
        """The dataset of every exportable video (its info.json), or None where no video is exportable."""
        from workers.export.lerobot import FeatureSpec, write_lerobot

        p = self.params
        camera = RobotCamera()
        episodes = self.episodes(ctx, ledger, camera)
        head = next(episodes, None)  # the first episode's robot view gives the dataset's rate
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
        if head is None or (head_view := camera.first) is None:  # the head's view is added with it
            return None
        return write_lerobot(
            lambda path, data: ctx.output.write_bytes(DATASET, data, member=path),
            itertools.chain([head], episodes),
            features,
            head_view.fps,
            p.image_size,
            p.robot_type,
            extra_info=lambda: {"cameras": camera.info()},
            codec=p.video_codec,
        )

    def episodes(self, ctx: CorpusContext, ledger: ExportLedger, camera: RobotCamera) -> Iterator[Episode]:
        """Each exportable video's episode, read when the writer asks for it (so the export holds one
        episode's frames at a time); every video goes into the ``ledger``, as an episode (with its robot
        view added to ``camera``) or skipped with the reason."""
        from workers.compose.confidence import longest_run

        p = self.params
        width, height = p.image_size
        for vid in progress.track(ctx.video_ids, unit="videos"):
            if missing := ctx.missing(vid):
                ledger.skip(vid, f"no finished {', '.join(missing)} output")
                continue
            inputs = ctx.inputs(vid)
            verdict = inputs.read_json(VERDICT, FeasibilityVerdict)
            if not verdict.passed and not p.include_failed:
                ledger.skip(vid, "feasibility failed: " + "; ".join(verdict.reasons), passed=False)
                continue
            trajectory = inputs.read_table(FINAL)
            confidence, share, short = confidence_verdict(trajectory, p.min_confident_share)
            if short:
                ledger.skip(vid, short, passed=verdict.passed, confident_share=round(share, 4))
                continue
            view = inputs.read_table(ROBOT_VIEW, columns=[c for c in ROBOT_VIEW_SCHEMA.names if c != "jpeg"])
            times = view.column("timestamp_s").to_numpy()
            # Each robot step replays one video frame: its row in the per-frame tables.
            rows = np.searchsorted(trajectory.column("frame_index").to_numpy(), view.column("frame_index").to_numpy())
            keep = longest_run(confidence) if p.cut_to_confident else (0, len(trajectory))
            steps = np.flatnonzero((rows >= keep[0]) & (rows < keep[1]))
            if len(steps) < 2:
                reason = "confidence: no two consecutive confident frames to cut to"
                ledger.skip(vid, reason, passed=verdict.passed, confident_share=round(share, 4))
                continue
            steps = np.arange(steps[0], steps[-1] + 1)
            rows = rows[steps]
            camera_columns = camera.add(inputs.read_json(ROBOT_VIEW_INFO, RobotViewInfo))
            gripper = view.column("gripper").to_numpy()[steps, None].astype(np.float64)
            if p.state == "joints":
                state = np.hstack([column_array(view, "joint_pos_rad", (7,))[steps], gripper])
            else:
                eef_quat = continuous_quaternions(column_array(view, "eef_quat_xyzw", (4,))[steps])
                state = np.hstack([column_array(view, "eef_t_xyz_m", (3,))[steps], eef_quat, gripper])
            object_pose = np.hstack(
                [
                    column_array(trajectory, "t_xyz_m", (3,))[rows],
                    continuous_quaternions(column_array(trajectory, "quat_xyzw", (4,))[rows]),
                ]
            )
            hands = read_hands(inputs)
            detected = hands.detected[rows]
            joints = np.where(detected[:, None, None], hands.joints_cam[rows], np.nan).reshape(len(rows), -1)
            frames = read_frames(inputs)
            demonstration = view.column("demonstration_s").to_numpy()[steps]
            prompt = inputs.read_table(VIDEO, columns=["prompt"]).column("prompt")[0].as_py()
            episode = Episode(
                task=prompt or p.default_task,
                vectors={
                    "observation.state": state,
                    "action": np.vstack([state[1:], state[-1:]]),
                    "source.object_pose": object_pose,
                    "source.hand_joints": joints,
                    "source.hand_detected": detected.astype(np.float32)[:, None],
                    "source.pose_confidence": confidence[rows].astype(np.float32)[:, None],
                },
                videos={IMAGE_KEY: letterboxed(rendered(inputs, steps), width, height)},
                beside={SOURCE_VIDEO: letterboxed(picked(frames, rows), width, height)} if p.source_video else {},
                metadata=camera_columns,
            )
            ledger.export(
                vid,
                passed=verdict.passed,
                confident_share=round(share, 4),
                first_frame=int(rows[0]),
                robot_duration_s=round(float(times[steps[-1]] - times[steps[0]]), 4),
                video_duration_s=round(float(demonstration[-1] - demonstration[0]), 4),
                task=episode.task,
                length=episode.length,
            )
            yield episode

    def publish(self, ctx: PublishContext) -> list[str]:
        from workers.export.lerobot import validate_lerobot

        assert ctx.corpus is not None
        record = ctx.corpus.read_json(EXPORT, ExportRecord)
        more = record.skipped - len(record.skipped_first)
        rest = f" and {more} more skipped videos (the stage's {EXPORT_VIDEOS.name} lists every one)" if more else ""
        if not record.exported:
            reasons = "; ".join(f"{k}: {v}" for k, v in record.skipped_first.items())
            raise PublishError(
                f"no video passed the feasibility check, nothing to export ({reasons}{rest}); "
                "--set include_failed=true exports them anyway"
            )
        ctx.corpus.download(DATASET, ctx.staging)
        try:
            validate_lerobot(ctx.staging)
        except ValueError as exc:
            raise PublishError(f"the written dataset failed validation, nothing was published: {exc}") from exc
        lines = [f"skipped {video_id}: {reason}" for video_id, reason in record.skipped_first.items()]
        lines += [f"...{rest}"] if rest else []
        return lines + [
            f"{plural(record.exported, 'episode')}, {plural(record.total_frames, 'frame')} at {record.fps} fps"
        ]
