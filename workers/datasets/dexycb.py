"""DexYCB in its official layout (``NVlabs/dex-ycb-toolkit``) -> a ground-truth corpus.

Layout read::

    <root>/calibration/intrinsics/<serial>_640x480.yml          color: {fx, fy, ppx, ppy}
    <root>/<subject>/<sequence>/meta.yml                        ycb_ids, ycb_grasp_ind, mano_sides, num_frames
    <root>/<subject>/<sequence>/<serial>/color_%06d.jpg
    <root>/<subject>/<sequence>/<serial>/aligned_depth_to_color_%06d.png   uint16 millimetres
    <root>/<subject>/<sequence>/<serial>/labels_%06d.npz        seg, pose_y [num_obj, 3, 4], joint_3d [1, 21, 3]

One video per (sequence, camera serial). ``pose_y`` is already in the OpenCV camera frame and
``joint_3d`` is in the OpenPose order, so no axis change is needed. The grasped object is
``pose_y[ycb_grasp_ind]``; an all-zero pose means "not annotated"; joints of -1 mean "no hand".
``seg`` labels 1..21 by YCB id and 255 for the hand.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Iterator

import numpy as np
import yaml

from workers.datasets.common import YCB_CLASSES, object_prompt, pose_to_quat_t, read_image_raw, read_rgb, safe_id
from workers.datasets.gt_corpus import GTVideo

FPS = 30.0
HAND_LABEL = 255


def _intrinsics(root: str, serial: str) -> tuple[float, float, float, float]:
    path = os.path.join(root, "calibration", "intrinsics", f"{serial}_640x480.yml")
    with open(path) as f:
        color = yaml.safe_load(f)["color"]
    return float(color["fx"]), float(color["fy"]), float(color["ppx"]), float(color["ppy"])


def iter_videos(root: str, serials: list[str] | None = None, limit: int | None = None) -> Iterator[GTVideo]:
    metas = sorted(glob.glob(os.path.join(root, "*", "*", "meta.yml")))
    if not metas:
        raise FileNotFoundError(f"{root!r} holds no <subject>/<sequence>/meta.yml: is this the DexYCB root?")
    produced = 0
    for meta_path in metas:
        sequence_dir = os.path.dirname(meta_path)
        with open(meta_path) as f:
            meta = yaml.safe_load(f)
        grasp = int(meta["ycb_grasp_ind"])
        ycb_id = int(meta["ycb_ids"][grasp])
        cams = sorted(d for d in os.listdir(sequence_dir) if os.path.isdir(os.path.join(sequence_dir, d)))
        for serial in cams:
            if serials and serial not in serials:
                continue
            if limit is not None and produced >= limit:
                return
            produced += 1
            yield _video(root, sequence_dir, serial, int(meta["num_frames"]), grasp, ycb_id, meta)


def _video(root, sequence_dir, serial, num_frames, grasp, ycb_id, meta) -> GTVideo:
    cam_dir = os.path.join(sequence_dir, serial)
    quats, trans, pose_valid, joints, joints_valid = [], [], [], [], []
    for i in range(num_frames):
        labels = np.load(os.path.join(cam_dir, f"labels_{i:06d}.npz"))
        pose = labels["pose_y"][grasp]
        q, t = pose_to_quat_t(pose[:, :3], pose[:, 3]) if np.any(pose) else (np.array([0, 0, 0, 1.0]), np.zeros(3))
        quats.append(q)
        trans.append(t)
        pose_valid.append(bool(np.any(pose)))
        j3d = labels["joint_3d"][0]
        joints.append(j3d)
        joints_valid.append(not np.all(j3d == -1))

    def frames():
        for i in range(num_frames):
            yield read_rgb(os.path.join(cam_dir, f"color_{i:06d}.jpg"))

    def depth():
        for i in range(num_frames):
            yield (
                read_image_raw(os.path.join(cam_dir, f"aligned_depth_to_color_{i:06d}.png")).astype(np.float64) / 1000.0
            )

    def masks():
        for i in range(num_frames):
            seg = np.load(os.path.join(cam_dir, f"labels_{i:06d}.npz"))["seg"]
            yield np.where(seg == ycb_id, 1, np.where(seg == HAND_LABEL, 2, 0)).astype(np.uint8)

    subject = os.path.basename(os.path.dirname(sequence_dir))
    side = (meta.get("mano_sides") or ["right"])[0]
    return GTVideo(
        video_id=safe_id(subject, os.path.basename(sequence_dir), serial),
        frames=zip(frames(), depth(), masks()),
        fps=FPS,
        intrinsics=_intrinsics(root, serial),
        prompt=object_prompt(YCB_CLASSES.get(ycb_id, f"object_{ycb_id}")),
        quat_xyzw=np.array(quats),
        t_xyz_m=np.array(trans),
        pose_valid=np.array(pose_valid),
        joints_cam_m=np.array(joints),
        joints_valid=np.array(joints_valid),
        handedness=side,
        depth_scale_m=1e-3,
    )
