"""One MCAP file per video with Foxglove's well-known schemas, written with ``foxglove-sdk``.

Topics (log time and message timestamps = the video's start time, the manifest's ``start_time``, plus the
frame's video timestamp; without a start time they count from 0, the Unix epoch):
- ``/camera/image``   CompressedImage (JPEG), frame ``camera``
- ``/camera/calibration`` CameraCalibration (pinhole K and P of the stored frames, no distortion),
  frame ``camera``, once per frame (Foxglove's image panel pairs it with the image to overlay the
  3D topics on it)
- ``/tf/object``      FrameTransform ``camera`` -> ``object`` (T_cam_obj)
- ``/tf/camera``      FrameTransform ``base`` -> ``camera0`` (T_base_cam of the first frame's camera), when
  retargeted: static, logged once at the first frame
- ``/tf/camera_motion`` FrameTransform ``camera0`` -> ``camera`` (T_cam0_cam, the point map's camera motion;
  the identity where the camera is taken as still), so the object and the end effector meet in ``base``
  however the camera moves
- ``/tf/eef``         FrameTransform ``base`` -> ``eef`` (T_base_eef), when retargeted
- ``/hand/skeleton``  SceneUpdate with the 21-joint skeleton as a line list, frame ``camera``
- ``/object/points``  PointCloud (float32 x, y, z), frame ``camera``
- ``/compose/fusion`` JSON ``{alpha, joint_weights[21], frame_index}`` per frame pair, plottable
- ``/tf/object_gt``   FrameTransform ``camera`` -> ``object_gt``: the corpus's ground truth T_cam_obj, when it has
  one, at the frames where it is valid (metric, in the ground truth's object frame: the estimate's object
  frame is the first frame's camera-aligned one and its scale the point map's, so compare their motion)
- ``/object/confidence`` JSON ``{confidence, rotation_sigma_deg, cue, frame_index}`` per frame, plottable
  (the anchor's per-frame confidence; ``cue`` names what drives the error), when the trajectory has it
Each file gets its own foxglove ``Context`` (the default one is process-global) and is written
under a temporary name, then renamed, so a reader never sees half a file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from workers.geometry.hand import HAND_BONES, KNUCKLE_LINE

SKELETON = HAND_BONES + KNUCKLE_LINE
FUSION_SCHEMA = {
    "type": "object",
    "title": "compose.Fusion",
    "properties": {
        "frame_index": {"type": "integer"},
        "alpha": {"type": "number"},
        "joint_weights": {"type": "array", "items": {"type": "number"}},
    },
}

CONFIDENCE_SCHEMA = {
    "type": "object",
    "title": "compose.Confidence",
    "properties": {
        "frame_index": {"type": "integer"},
        "confidence": {"type": "number"},
        "rotation_sigma_deg": {"type": "number"},
        "cue": {"type": "string"},
    },
}


@dataclass
class VideoStreams:
    timestamps_s: np.ndarray  # (T,)
    frame_index: np.ndarray  # (T,)
    jpegs: list[bytes]
    object_quat_xyzw: np.ndarray  # (T, 4) T_cam_obj
    object_t_m: np.ndarray  # (T, 3)
    joints_cam_m: np.ndarray  # (T, 21, 3), NaN without a hand
    points: list[np.ndarray]  # per frame (K, 3) float32
    intrinsics: tuple[float, float, float, float]  # fx, fy, cx, cy in pixels of the stored frames
    image_size: tuple[int, int]  # width, height of the stored frames
    alpha: np.ndarray  # (T-1,)
    joint_weights: np.ndarray  # (T-1, 21)
    base_cam: tuple[np.ndarray, np.ndarray] | None = None  # (quat_xyzw, t) T_base_cam of the first frame
    cam_quat_xyzw: np.ndarray | None = None  # (T, 4) T_cam0_cam (None: a still camera)
    cam_t_m: np.ndarray | None = None  # (T, 3)
    eef_quat_xyzw: np.ndarray | None = None  # (T, 4) T_base_eef
    eef_t_m: np.ndarray | None = None
    confidence: np.ndarray | None = None  # (T,) 0..1
    rotation_sigma_deg: np.ndarray | None = None  # (T,)
    confidence_cue: list[str] | None = None  # (T,)
    gt_quat_xyzw: np.ndarray | None = None  # (T, 4) ground-truth T_cam_obj
    gt_t_m: np.ndarray | None = None  # (T, 3)
    gt_valid: np.ndarray | None = None  # (T,) bool
    start_ns: int = 0  # capture time of the first frame, ns since the Unix epoch (0: unknown)


def write_video_mcap(path: str, s: VideoStreams) -> None:
    import foxglove
    from foxglove import channels as ch
    from foxglove import messages as m

    def clock_ns(seconds: float) -> int:
        """The capture's clock at video time ``seconds``: log time and message stamps alike."""
        return s.start_ns + int(round(seconds * 1e9))

    def stamp(seconds: float):
        ns = clock_ns(seconds)
        return m.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    def transform(t: float, parent: str, child: str, quat, trans):
        return m.FrameTransform(
            timestamp=stamp(t),
            parent_frame_id=parent,
            child_frame_id=child,
            translation=m.Vector3(x=float(trans[0]), y=float(trans[1]), z=float(trans[2])),
            rotation=m.Quaternion(x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])),
        )

    tmp = f"{path}.tmp-{os.getpid()}"
    context = foxglove.Context()
    with foxglove.open_mcap(tmp, allow_overwrite=True, context=context):
        image = ch.CompressedImageChannel("/camera/image", context=context)
        calibration = ch.CameraCalibrationChannel("/camera/calibration", context=context)
        fx, fy, cx, cy = (float(v) for v in s.intrinsics)
        width, height = s.image_size
        tf_object = ch.FrameTransformChannel("/tf/object", context=context)
        tf_motion = ch.FrameTransformChannel("/tf/camera_motion", context=context)
        still = np.tile([0.0, 0.0, 0.0, 1.0], (len(s.timestamps_s), 1)), np.zeros((len(s.timestamps_s), 3))
        motion = (s.cam_quat_xyzw, s.cam_t_m) if s.cam_quat_xyzw is not None and s.cam_t_m is not None else still
        skeleton = ch.SceneUpdateChannel("/hand/skeleton", context=context)
        cloud = ch.PointCloudChannel("/object/points", context=context)
        fusion = foxglove.Channel("/compose/fusion", schema=FUSION_SCHEMA, context=context)
        retargeted = s.base_cam is not None and s.eef_t_m is not None
        rated = s.confidence is not None and s.rotation_sigma_deg is not None and s.confidence_cue is not None
        if rated:
            confidence = foxglove.Channel("/object/confidence", schema=CONFIDENCE_SCHEMA, context=context)
        truth = s.gt_quat_xyzw is not None and s.gt_t_m is not None and s.gt_valid is not None
        if truth:
            tf_truth = ch.FrameTransformChannel("/tf/object_gt", context=context)
        if retargeted:
            tf_camera = ch.FrameTransformChannel("/tf/camera", context=context)
            tf_eef = ch.FrameTransformChannel("/tf/eef", context=context)
        fields = [
            m.PackedElementField(name=n, offset=4 * k, type=m.PackedElementFieldNumericType.Float32)
            for k, n in enumerate("xyz")
        ]
        for k, t in enumerate(s.timestamps_s):
            ns = clock_ns(t)
            image.log(
                m.CompressedImage(timestamp=stamp(t), frame_id="camera", data=s.jpegs[k], format="jpeg"), log_time=ns
            )
            calibration.log(
                m.CameraCalibration(
                    timestamp=stamp(t),
                    frame_id="camera",
                    width=int(width),
                    height=int(height),
                    distortion_model="plumb_bob",
                    D=[0.0] * 5,
                    K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                    R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                    P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
                ),
                log_time=ns,
            )
            tf_object.log(transform(t, "camera", "object", s.object_quat_xyzw[k], s.object_t_m[k]), log_time=ns)
            tf_motion.log(transform(t, "camera0", "camera", motion[0][k], motion[1][k]), log_time=ns)
            if truth and s.gt_valid[k]:
                tf_truth.log(transform(t, "camera", "object_gt", s.gt_quat_xyzw[k], s.gt_t_m[k]), log_time=ns)
            if retargeted:
                if k == 0:
                    tf_camera.log(transform(t, "base", "camera0", s.base_cam[0], s.base_cam[1]), log_time=ns)
                tf_eef.log(transform(t, "base", "eef", s.eef_quat_xyzw[k], s.eef_t_m[k]), log_time=ns)
            joints = s.joints_cam_m[k]
            lines = []
            if np.isfinite(joints).all():
                points = [m.Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in joints]
                lines.append(
                    m.LinePrimitive(
                        type=m.LinePrimitiveLineType.LineList,
                        thickness=0.004,
                        points=points,
                        indices=[i for bone in SKELETON for i in bone],
                        color=m.Color(r=1.0, g=0.6, b=0.1, a=1.0),
                    )
                )
            skeleton.log(
                m.SceneUpdate(entities=[m.SceneEntity(timestamp=stamp(t), frame_id="camera", id="hand", lines=lines)]),
                log_time=ns,
            )
            xyz = np.ascontiguousarray(s.points[k], dtype=np.float32).reshape(-1, 3)
            cloud.log(
                m.PointCloud(
                    timestamp=stamp(t),
                    frame_id="camera",
                    pose=m.Pose(position=m.Vector3(), orientation=m.Quaternion(w=1.0)),
                    point_stride=12,
                    fields=fields,
                    data=xyz.tobytes(),
                ),
                log_time=ns,
            )
            if rated:
                confidence.log(
                    {
                        "frame_index": int(s.frame_index[k]),
                        "confidence": float(s.confidence[k]),  # type: ignore[index]
                        "rotation_sigma_deg": float(s.rotation_sigma_deg[k]),  # type: ignore[index]
                        "cue": s.confidence_cue[k],  # type: ignore[index]
                    },
                    log_time=ns,
                )
            if k < len(s.alpha):
                fusion.log(
                    {
                        "frame_index": int(s.frame_index[k]),
                        "alpha": float(s.alpha[k]),
                        "joint_weights": [float(w) for w in s.joint_weights[k]],
                    },
                    log_time=ns,
                )
    os.replace(tmp, path)
