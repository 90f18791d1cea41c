"""HOI4D in its official layout (``leolyliu/HOI4D-Instructions``) -> a ground-truth corpus.

Layout read (each sequence is a path ``ZY2021080000*/H*/C*/N*/S*/s*/T*``: camera, human, object class,
instance, room, layout, task)::

    <root>/<seq>/align_rgb/00000.jpg ...     colour frames at 15 fps, as HOI4D's utils/decode.py writes them
    <root>/<seq>/align_depth/00000.png ...   aligned depth, 16-bit millimetres
    <root>/<seq>/objpose/<frame>.json        {"dataList" or "objects": [{"center", "rotation", "dimensions"}]}
    <cameras>/<ZY2021080000*>/intrin.npy     3x3 intrinsics of each camera
    <handpose>/<seq>/<frame>.pickle          right-hand MANO: poseCoeff (48), beta (10), trans (3), kps2D
    <root>/<seq>/2Dseg/mask/00000.png ...    2D motion segmentation, RGB colour-coded labels

The object pose is ``X_cam = R X_obj + center`` with ``R`` from the intrinsic "XYZ" Euler angles in
``rotation`` (radians), as HOI4D's own ``read_rtd`` reads it; the first entry is the object (rigid
categories). Articulated categories (laptop, storage furniture, safe, bucket, scissors, pliers, trash
can, lamp, stapler) are excluded, as in the paper, unless asked for. Hand joints come from the MANO
parameters through the user's MANO model (``workers.datasets.mano``), reordered to OpenPose; without
``--handpose`` the hands are left out (perception backends give them). The 2D masks colour label k
with entry k of the PASCAL VOC palette (HOI4D's ``utils/color_map.py``); which part each label is, per
category, is HOI4D's ``definitions/motion segmentation/label.csv``: label 1 is the manipulated object
(for an articulated category, its first part), label 2 the right hand, and the chair's label 3 and the
bucket's and lamp's label 6 the left hand; other labels (a second mug, a ball, an apple) are
background here. Masks become the corpus's ``masks.parquet`` (0 background, 1 object, 2 hand), for
the ``provided`` mask backend; a frame without a mask file gets an empty mask (logged), a sequence
without ``2Dseg/mask`` none.
Frame files may be numbered with or without zero padding. ``sequences``: a list of sequence paths,
one per line (HOI4D's ``release.txt`` or its test list), default every sequence under ``root``.
"""

from __future__ import annotations

import glob
import json
import logging
import os
from collections.abc import Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from workers.datasets.common import (
    MANO_TO_OPENPOSE,
    frame_stride,
    load_dataset_pickle,
    pose_to_quat_t,
    read_image_raw,
    read_rgb,
    safe_id,
)
from workers.datasets.gt_corpus import GTVideo

FPS = 15.0
DEPTH_UNIT_M = 0.001
CATEGORIES = {
    1: "toy car",
    2: "mug",
    3: "laptop",
    4: "storage furniture",
    5: "bottle",
    6: "safe",
    7: "bowl",
    8: "bucket",
    9: "scissors",
    11: "pliers",
    12: "kettle",
    13: "knife",
    14: "trash can",
    17: "lamp",
    18: "stapler",
    20: "chair",
}
"""HOI4D's object classes (the C* of a sequence path)."""
ARTICULATED = {3, 4, 6, 8, 9, 11, 14, 17, 18}
SEQUENCE_DEPTH = 7
OBJECT_LABEL = 1
HAND_LABELS = {8: (2, 6), 17: (2, 6), 20: (2, 3)}
"""Per category, the 2D mask labels that are hands (label.csv); every other category's is 2, the right hand."""

log = logging.getLogger("compose")


def voc_palette(count: int) -> np.ndarray:
    """(count, 3) uint8 RGB colour of each label: label k's bits 0, 1, 2, 3, 4, 5 ... go to red, green, blue,
    red, green, blue ..., most significant bit of each channel first (the PASCAL VOC palette)."""
    labels = np.arange(count)
    palette = np.zeros((count, 3), np.uint8)
    for bit in range(8):
        for channel in range(3):
            palette[:, channel] |= (((labels >> (3 * bit + channel)) & 1) << (7 - bit)).astype(np.uint8)
    return palette


LABEL_COLOURS = voc_palette(8)


def mask_labels(rgb: np.ndarray, category: int) -> np.ndarray:
    """(H, W) labels (0 background, 1 object, 2 hand) of one colour-coded HOI4D 2D mask (RGB order)."""
    palette = LABEL_COLOURS
    labels = np.zeros(rgb.shape[:2], np.uint8)
    for label, value in ((OBJECT_LABEL, 1), *((hand, 2) for hand in HAND_LABELS.get(category, (2,)))):
        labels[np.all(rgb == palette[label], axis=-1)] = value
    return labels


def iter_videos(
    root: str,
    cameras: str | None = None,
    handpose: str | None = None,
    mano: str | None = None,
    sequences: str | None = None,
    include_articulated: bool = False,
    limit: int | None = None,
    max_frames: int | None = None,
) -> Iterator[GTVideo]:
    paths = _sequence_paths(root, sequences)
    cameras = cameras or os.path.join(root, "camera_params")
    model = None
    if handpose is not None:
        if mano is None:
            raise ValueError("HOI4D hand poses are MANO parameters: pass --mano, the folder holding MANO_RIGHT.pkl")
        from workers.datasets.mano import load_mano

        model = load_mano(mano, "right")
    produced = 0
    for path in paths:
        category = _category(path)
        if category in ARTICULATED and not include_articulated:
            continue
        if limit is not None and produced >= limit:
            return
        produced += 1
        yield _video(root, path, cameras, handpose, model, category, max_frames)


def _sequence_paths(root: str, sequences: str | None) -> list[str]:
    if sequences is not None:
        with open(sequences) as f:
            paths = [line.strip().strip("/") for line in f if line.strip()]
        missing = [p for p in paths if not os.path.isdir(os.path.join(root, p, "align_rgb"))]
        if missing:
            raise FileNotFoundError(
                f"{len(missing)} of the {len(paths)} sequences listed in {sequences!r} are not under {root!r} "
                f"(first: {missing[0]}); download them or list only those you have"
            )
        return paths
    found = sorted(
        os.path.relpath(os.path.dirname(d), root)
        for d in glob.glob(os.path.join(root, *["*"] * SEQUENCE_DEPTH, "align_rgb"))
    )
    if not found:
        raise FileNotFoundError(
            f"{root!r} has no ZY*/H*/C*/N*/S*/s*/T*/align_rgb folders: is this the HOI4D release root?"
        )
    return found


def _category(path: str) -> int:
    part = path.split("/")[2]
    if not part.startswith("C") or not part[1:].isdigit():
        raise ValueError(f"HOI4D sequence {path!r}: its third part should be the object class C<k>")
    return int(part[1:])


def _numbered(folder: str, extension: str) -> dict[int, str]:
    """Frame number -> file, for files named by their (zero-padded or not) frame number."""
    out = {}
    for name in os.listdir(folder) if os.path.isdir(folder) else []:
        stem, ext = os.path.splitext(name)
        if ext == extension and stem.isdigit():
            out[int(stem)] = os.path.join(folder, name)
    return out


def _mask(masks: dict[int, str], frame: int, shape: tuple[int, ...], category: int) -> np.ndarray:
    if frame not in masks:
        return np.zeros(shape, np.uint8)
    labels = mask_labels(read_rgb(masks[frame]), category)
    if labels.shape != shape:
        raise ValueError(f"HOI4D mask {masks[frame]!r} is {labels.shape[::-1]} but its frame is {shape[::-1]} (W, H)")
    return labels


def object_pose(path: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, t) of the first annotated part in an objpose file, or None when it has none."""
    with open(path) as f:
        content = json.load(f)
    parts = content.get("dataList") or content.get("objects") or []
    if not parts:
        return None
    first = parts[0]
    rotation = Rotation.from_euler("XYZ", [first["rotation"][k] for k in "xyz"]).as_matrix()
    return rotation, np.array([first["center"][k] for k in "xyz"], np.float64)


def _video(
    root: str, path: str, cameras: str, handpose: str | None, model, category: int, max_frames: int | None
) -> GTVideo:
    folder = os.path.join(root, path)
    images = _numbered(os.path.join(folder, "align_rgb"), ".jpg")
    if not images:
        raise FileNotFoundError(
            f"{folder}/align_rgb holds no decoded frames (00000.jpg ...): decode image.mp4 and depth_video.avi "
            "at 15 fps first, as HOI4D's utils/decode.py does"
        )
    depths = _numbered(os.path.join(folder, "align_depth"), ".png")
    masks = _numbered(os.path.join(folder, "2Dseg", "mask"), ".png")
    poses = _numbered(os.path.join(folder, "objpose"), ".json")
    hands = _numbered(os.path.join(handpose, path), ".pickle") if handpose is not None else {}
    camera = path.split("/")[0]
    intrinsics_path = os.path.join(cameras, camera, "intrin.npy")
    if not os.path.isfile(intrinsics_path):
        raise FileNotFoundError(f"{intrinsics_path!r} does not exist: pass --cameras, HOI4D's camera_params folder")
    k = np.load(intrinsics_path)
    frames = sorted(images)
    stride = frame_stride(len(frames), max_frames)
    frames = frames[::stride]
    quats, trans, valid, joints, joints_valid = [], [], [], [], []
    for frame in frames:
        pose = object_pose(poses[frame]) if frame in poses else None
        q, t = pose_to_quat_t(*pose) if pose is not None else (np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3))
        quats.append(q)
        trans.append(t)
        valid.append(pose is not None)
        if model is not None and frame in hands:
            from workers.datasets.mano import mano_joints

            hand = load_dataset_pickle(hands[frame])
            joints.append(mano_joints(model, hand["poseCoeff"], hand["beta"], hand["trans"])[MANO_TO_OPENPOSE])
            joints_valid.append(True)
        else:
            joints.append(np.zeros((21, 3)))
            joints_valid.append(False)

    unmasked = [frame for frame in frames if frame not in masks] if masks else []
    if unmasked:
        log.warning(
            "HOI4D %s: %d of %d frames have no 2Dseg mask (first: %d); they get an empty mask",
            path,
            len(unmasked),
            len(frames),
            unmasked[0],
        )

    def read_frames():
        for frame in frames:
            depth = read_image_raw(depths[frame]).astype(np.float64) * DEPTH_UNIT_M if frame in depths else None
            rgb = read_rgb(images[frame])
            yield rgb, depth, _mask(masks, frame, rgb.shape[:2], category) if masks else None

    return GTVideo(
        video_id=safe_id("hoi4d", path),
        frames=read_frames(),
        fps=FPS / stride,
        intrinsics=(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])),
        prompt=f"pick up the {CATEGORIES.get(category, 'object')}",
        quat_xyzw=np.array(quats),
        t_xyz_m=np.array(trans),
        pose_valid=np.array(valid),
        joints_cam_m=np.array(joints) if model is not None else None,
        joints_valid=np.array(joints_valid) if model is not None else None,
        handedness="right",
    )
