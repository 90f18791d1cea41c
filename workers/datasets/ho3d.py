"""HO-3D v2 / v3 in its official layout (``shreyashampali/ho3d``) -> a ground-truth corpus.

Layout read::

    <root>/<split>/<SEQ>/rgb/<id>.png (v2) or .jpg (v3)
    <root>/<split>/<SEQ>/depth/<id>.png      depth in the green and red channels
    <root>/<split>/<SEQ>/meta/<id>.pkl       objRot (axis-angle), objTrans, objName, camMat, handJoints3D

HO-3D stores poses in an OpenGL camera frame (y up, object along -z), ``X_cam = R(objRot) X_obj +
objTrans``; we convert to OpenCV with diag(1, -1, -1) on the left, exactly what HO-3D's own
projection does before applying ``camMat``. ``handJoints3D`` is in MANO order and is reordered to
OpenPose; the evaluation split holds only the root joint, so its hands are marked invalid. Frames
with ``objRot = None`` are marked invalid. Depth: ``(R + 256 G) * 0.00012498664727900177`` metres.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Iterator
from itertools import repeat

import numpy as np

from workers.datasets.common import (
    MANO_TO_OPENPOSE,
    OPENCV_FROM_OPENGL,
    frame_stride,
    load_dataset_pickle,
    object_prompt,
    pose_to_quat_t,
    read_image_raw,
    read_rgb,
    safe_id,
)
from workers.datasets.gt_corpus import GTVideo
from workers.geometry.rotations import rotvec_to_matrix

FPS = 30.0
DEPTH_SCALE_M = 0.00012498664727900177


def decode_depth(bgr: np.ndarray) -> np.ndarray:
    """HO-3D depth PNG (as loaded by OpenCV, BGR) -> metres."""
    return (bgr[:, :, 2].astype(np.float64) + 256.0 * bgr[:, :, 1].astype(np.float64)) * DEPTH_SCALE_M


def iter_videos(
    root: str, split: str = "train", limit: int | None = None, max_frames: int | None = None
) -> Iterator[GTVideo]:
    """Each sequence of ``split``; one longer than ``max_frames`` keeps every k-th frame (``frame_stride``)."""
    sequences = sorted(d for d in glob.glob(os.path.join(root, split, "*")) if os.path.isdir(os.path.join(d, "meta")))
    if not sequences:
        raise FileNotFoundError(f"{root!r} has no {split}/<SEQ>/meta folders: is this the HO-3D root?")
    for count, sequence_dir in enumerate(sequences):
        if limit is not None and count >= limit:
            return
        yield _video(sequence_dir, split, max_frames)


def _video(sequence_dir: str, split: str, max_frames: int | None) -> GTVideo:
    ids = sorted(os.path.splitext(n)[0] for n in os.listdir(os.path.join(sequence_dir, "meta")) if n.endswith(".pkl"))
    stride = frame_stride(len(ids), max_frames)
    ids = ids[::stride]
    rgb_dir = os.path.join(sequence_dir, "rgb")
    extension = ".jpg" if os.path.exists(os.path.join(rgb_dir, ids[0] + ".jpg")) else ".png"
    quats, trans, pose_valid, joints, joints_valid = [], [], [], [], []
    cam, name = None, None
    for frame_id in ids:
        meta = load_dataset_pickle(os.path.join(sequence_dir, "meta", frame_id + ".pkl"))
        cam = meta["camMat"] if cam is None and meta.get("camMat") is not None else cam
        name = meta.get("objName") or name
        if meta.get("objRot") is None or meta.get("objTrans") is None:
            quats.append(np.array([0, 0, 0, 1.0]))
            trans.append(np.zeros(3))
            pose_valid.append(False)
        else:
            rotation = OPENCV_FROM_OPENGL @ rotvec_to_matrix(np.asarray(meta["objRot"], np.float64).reshape(3))
            q, t = pose_to_quat_t(rotation, OPENCV_FROM_OPENGL @ np.asarray(meta["objTrans"], np.float64).reshape(3))
            quats.append(q)
            trans.append(t)
            pose_valid.append(True)
        hand = meta.get("handJoints3D")
        hand = None if hand is None else np.asarray(hand, np.float64)
        if hand is not None and hand.shape == (21, 3):
            joints.append((hand @ OPENCV_FROM_OPENGL)[MANO_TO_OPENPOSE])
            joints_valid.append(True)
        else:
            joints.append(np.zeros((21, 3)))
            joints_valid.append(False)
    if cam is None:
        raise ValueError(f"{sequence_dir!r}: no frame has camMat")
    cam = np.asarray(cam, np.float64)

    def frames():
        for frame_id in ids:
            yield read_rgb(os.path.join(rgb_dir, frame_id + extension))

    has_depth = os.path.isdir(os.path.join(sequence_dir, "depth"))

    def depth():
        for frame_id in ids:
            yield (
                decode_depth(read_image_raw(os.path.join(sequence_dir, "depth", frame_id + ".png")))
                if has_depth
                else None
            )

    sequence = os.path.basename(sequence_dir)
    return GTVideo(
        video_id=safe_id("ho3d", split, sequence),
        frames=zip(frames(), depth(), repeat(None)),
        fps=FPS / stride,
        intrinsics=(cam[0, 0], cam[1, 1], cam[0, 2], cam[1, 2]),
        prompt=object_prompt(name) if name else None,
        quat_xyzw=np.array(quats),
        t_xyz_m=np.array(trans),
        pose_valid=np.array(pose_valid),
        joints_cam_m=np.array(joints),
        joints_valid=np.array(joints_valid),
        handedness="right",
        depth_scale_m=1e-4,
    )
