"""DexYCB in its official layout (``NVlabs/dex-ycb-toolkit``) -> a ground-truth corpus.

Layout read::

    <root>/calibration/intrinsics/<serial>_640x480.yml          color: {fx, fy, ppx, ppy}
    <root>/<subject>/<sequence>/meta.yml                        ycb_ids, ycb_grasp_ind, mano_sides, num_frames
    <root>/<subject>/<sequence>/<serial>/color_%06d.jpg
    <root>/<subject>/<sequence>/<serial>/aligned_depth_to_color_%06d.png   uint16 millimetres
    <root>/<subject>/<sequence>/<serial>/labels_%06d.npz        seg, pose_y [num_obj, 3, 4], joint_3d [1, 21, 3]

One video per (sequence, camera serial). ``split`` / ``subset`` select one of the dataset's official
splits (the benchmark's s0 seen, s1 unseen subjects, s2 unseen cameras, s3 unseen grasped objects;
train / val / test), as the DexYCB toolkit defines them: by subject, by camera serial and by each
subject's sequence position among its 100 sequences in name order (20 grasped objects x 5 trials;
the paper's S3 test is 3 held-out objects, 150 sequences x 8 cameras).

``pose_y`` is already in the OpenCV camera frame and ``joint_3d`` is in the OpenPose order, so no
axis change is needed. The grasped object is ``pose_y[ycb_grasp_ind]``; an all-zero pose means "not
annotated"; joints of -1 mean "no hand". ``seg`` labels 1..21 by YCB id and 255 for the hand.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Callable, Iterator

import numpy as np
import yaml

from workers.datasets.common import (
    YCB_CLASSES,
    frame_stride,
    object_prompt,
    pose_to_quat_t,
    read_image_raw,
    read_rgb,
    safe_id,
)
from workers.datasets.gt_corpus import GTVideo

FPS = 30.0
HAND_LABEL = 255


SUBJECTS = tuple(
    f"{date}-subject-{k:02d}"
    for k, date in enumerate(
        (20200709, 20200813, 20200820, 20200903, 20200908, 20200918, 20200928, 20201002, 20201015, 20201022), 1
    )
)
SERIALS = (
    "836212060125",
    "839512060362",
    "840412060917",
    "841412060263",
    "932122060857",
    "932122060861",
    "932122061900",
    "932122062010",
)
SEQUENCES_PER_SUBJECT = 100
SUBSETS = ("train", "val", "test")


def _everything(_: int) -> bool:
    return True


def split_members(setup: str, subset: str) -> tuple[set[int], set[int], Callable[[int], bool]]:
    """The official split ``setup`` (s0..s3), ``subset`` (train / val / test): (subject indices into
    ``SUBJECTS``, camera indices into ``SERIALS``, which sequence positions 0..99 of each subject)."""
    subjects, cameras = set(range(len(SUBJECTS))), set(range(len(SERIALS)))
    held_out = {"val": (3, 19), "test": (7, 11, 15)}  # s3: object groups (position // 5) kept out of training
    rules: dict[tuple[str, str], tuple[set[int], set[int], Callable[[int], bool]]] = {
        ("s0", "train"): (subjects, cameras, lambda i: i % 5 != 4),
        ("s0", "val"): ({0, 1}, cameras, lambda i: i % 5 == 4),
        ("s0", "test"): (subjects - {0, 1}, cameras, lambda i: i % 5 == 4),
        ("s1", "train"): ({0, 1, 2, 3, 4, 5, 9}, cameras, _everything),
        ("s1", "val"): ({6}, cameras, _everything),
        ("s1", "test"): ({7, 8}, cameras, _everything),
        ("s2", "train"): (subjects, {0, 1, 2, 3, 4, 5}, _everything),
        ("s2", "val"): (subjects, {6}, _everything),
        ("s2", "test"): (subjects, {7}, _everything),
        ("s3", "train"): (subjects, cameras, lambda i: i // 5 not in held_out["val"] + held_out["test"]),
        ("s3", "val"): (subjects, cameras, lambda i: i // 5 in held_out["val"]),
        ("s3", "test"): (subjects, cameras, lambda i: i // 5 in held_out["test"]),
    }
    if (setup, subset) not in rules:
        raise ValueError(
            f"DexYCB split {setup!r} / subset {subset!r}: choose --split s0, s1, s2 or s3 and --subset "
            f"{', '.join(SUBSETS)}"
        )
    return rules[(setup, subset)]


def _selected_sequences(root: str, metas: list[str], setup: str, subset: str) -> list[str]:
    """The meta.yml paths of the split's sequences (every subject must hold its 100 sequences: the splits
    are defined by position)."""
    subjects, _, sequence_ok = split_members(setup, subset)
    by_subject: dict[str, list[str]] = {}
    for meta in metas:
        by_subject.setdefault(os.path.basename(os.path.dirname(os.path.dirname(meta))), []).append(meta)
    chosen = []
    for index in sorted(subjects):
        subject = SUBJECTS[index]
        found = sorted(by_subject.get(subject, []))
        if len(found) != SEQUENCES_PER_SUBJECT:
            raise ValueError(
                f"DexYCB {subject} holds {len(found)} sequences under {root!r}, not {SEQUENCES_PER_SUBJECT}: the "
                "official splits pick sequences by position, so download the subject whole (or import without --split)"
            )
        chosen += [meta for position, meta in enumerate(found) if sequence_ok(position)]
    return chosen


def _intrinsics(root: str, serial: str) -> tuple[float, float, float, float]:
    path = os.path.join(root, "calibration", "intrinsics", f"{serial}_640x480.yml")
    with open(path) as f:
        color = yaml.safe_load(f)["color"]
    return float(color["fx"]), float(color["fy"]), float(color["ppx"]), float(color["ppy"])


def iter_videos(
    root: str,
    serials: list[str] | None = None,
    limit: int | None = None,
    split: str | None = None,
    subset: str | None = None,
    max_frames: int | None = None,
) -> Iterator[GTVideo]:
    """Every (sequence, camera) video, or those of the official ``split`` (s0..s3) and ``subset``; a
    sequence longer than ``max_frames`` keeps every k-th frame (``frame_stride``)."""
    metas = sorted(glob.glob(os.path.join(root, "*", "*", "meta.yml")))
    if not metas:
        raise FileNotFoundError(f"{root!r} holds no <subject>/<sequence>/meta.yml: is this the DexYCB root?")
    if split is not None or subset is not None:
        if split is None or subset is None:
            raise ValueError("DexYCB: --split (s0..s3) and --subset (train, val, test) go together")
        metas = _selected_sequences(root, metas, split, subset)
        cameras = {SERIALS[i] for i in split_members(split, subset)[1]}
        serials = [s for s in (serials or SERIALS) if s in cameras]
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
            yield _video(root, sequence_dir, serial, int(meta["num_frames"]), grasp, ycb_id, meta, max_frames)


def _video(root, sequence_dir, serial, num_frames, grasp, ycb_id, meta, max_frames) -> GTVideo:
    cam_dir = os.path.join(sequence_dir, serial)
    stride = frame_stride(num_frames, max_frames)
    kept = range(0, num_frames, stride)
    quats, trans, pose_valid, joints, joints_valid = [], [], [], [], []
    for i in kept:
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
        for i in kept:
            yield read_rgb(os.path.join(cam_dir, f"color_{i:06d}.jpg"))

    def depth():
        for i in kept:
            yield (
                read_image_raw(os.path.join(cam_dir, f"aligned_depth_to_color_{i:06d}.png")).astype(np.float64) / 1000.0
            )

    def masks():
        for i in kept:
            seg = np.load(os.path.join(cam_dir, f"labels_{i:06d}.npz"))["seg"]
            yield np.where(seg == ycb_id, 1, np.where(seg == HAND_LABEL, 2, 0)).astype(np.uint8)

    subject = os.path.basename(os.path.dirname(sequence_dir))
    side = (meta.get("mano_sides") or ["right"])[0]
    return GTVideo(
        video_id=safe_id(subject, os.path.basename(sequence_dir), serial),
        frames=zip(frames(), depth(), masks()),
        fps=FPS / stride,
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
