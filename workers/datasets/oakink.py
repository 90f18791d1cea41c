"""OakInk-Image (v1) in its official layout (``oakink/OakInk``, ``oikit/oi_image``) -> a ground-truth corpus.

Layout read::

    <root>/image/anno/seq_all.json          entries [seq_id, hand_index, frame_index, view_index]
    <root>/image/stream_release_v2/<seq_id>/<view>_color_<frame>.png
                                            views north_east, south_east, north_west, south_west
    <root>/image/anno/{cam_intr,hand_j,obj_transf}/<entry joined by "__", "/" -> "__">.pkl

One video per (sequence, view), frames in OakInk's own order (hand_index * 1000 + frame_index).
``obj_transf`` maps object to camera (OpenCV) and ``hand_j`` is (21, 3) in the camera frame.
Each object's category comes from OakInk-Shape's folders, ``<root>/shape/oakink_shape_v2/<category>/<obj_id>/``
(OakInk-Image itself names objects by id only): sequences of an articulated category, whose parts
move against each other so that one rigid pose per frame does not describe them, are left out as the
paper leaves them out, unless ``include_articulated``. OakInk marks no object as articulated; the
categories taken as such are ``ARTICULATED_CATEGORIES``, those whose parts turn about a hinge or slide.
The joints' order is not documented by OakInk; manotorch, which produced them, emits the
OpenPose order, which is the default here (``joint_order="mano"`` reorders from MANO instead).
Sequence category ``<object>_<intent>_<subject>``: intent 0004 is the bimanual hand-over, which
the paper excludes and so do we unless ``include_handover``. ``split`` / ``subset`` read one of the
official splits instead of ``seq_all.json`` (the same entries, fewer): ``split0`` (default), ``split1``
(unseen subjects), ``split2`` (unseen objects) from ``anno/split/<split>/seq_{train,test}.json``
(subsets ``train+val`` and ``test``) and ``anno/split_train_val/<split>/example_split_{train,val}.json``
(``train``, ``val``); the paper evaluates on ``split0`` ``test``.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from collections.abc import Iterator
from typing import Literal

import numpy as np

from workers.datasets.common import (
    MANO_TO_OPENPOSE,
    frame_stride,
    load_dataset_pickle,
    pose_to_quat_t,
    read_rgb,
    safe_id,
)
from workers.datasets.gt_corpus import GTVideo

FPS = 30.0
VIEWS = ("north_east_color", "south_east_color", "north_west_color", "south_west_color")
INTENTS = {"0001": "use", "0002": "hold", "0003": "lift up", "0004": "hand over"}
HANDOVER = "0004"
ARTICULATED_CATEGORIES = frozenset({"binoculars", "eyeglasses", "headphones", "pincer", "scissors", "stapler"})
SHAPE_FOLDER = os.path.join("shape", "oakink_shape_v2")


SPLITS = ("split0", "split1", "split2")
SUBSETS = ("train+val", "train", "val", "test")


def index_file(root: str, split: str | None, subset: str | None) -> str:
    """The entry list to read: ``seq_all.json``, or the official ``split`` / ``subset`` file."""
    anno = os.path.join(root, "image", "anno")
    if split is None and subset is None:
        return os.path.join(anno, "seq_all.json")
    if split not in SPLITS or subset not in SUBSETS:
        raise ValueError(
            f"OakInk split {split!r} / subset {subset!r}: choose --split {', '.join(SPLITS)} (split0 is the default "
            f"split the paper tests on) and --subset {', '.join(SUBSETS)}"
        )
    if subset in ("train+val", "test"):
        return os.path.join(anno, "split", split, f"seq_{'train' if subset == 'train+val' else 'test'}.json")
    return os.path.join(anno, "split_train_val", split, f"example_split_{subset}.json")


def object_categories(root: str) -> dict[str, str]:
    """Each object id's category, from the folders of OakInk-Shape (``<category>/<obj_id>/``)."""
    shape = os.path.join(root, SHAPE_FOLDER)
    if not os.path.isdir(shape):
        raise FileNotFoundError(
            f"{shape!r} does not exist: OakInk's object categories, which tell the articulated objects the paper "
            "leaves out, come from OakInk-Shape's folders; put its oakink_shape_v2 under <root>/shape, or pass "
            "--include-articulated to keep every object"
        )
    categories: dict[str, str] = {}
    for category in sorted(os.listdir(shape)):
        folder = os.path.join(shape, category)
        if os.path.isdir(folder):
            for obj_id in os.listdir(folder):
                categories.setdefault(obj_id, category)
    return categories


def iter_videos(
    root: str,
    include_handover: bool = False,
    include_articulated: bool = False,
    joint_order: Literal["openpose", "mano"] = "openpose",
    limit: int | None = None,
    split: str | None = None,
    subset: str | None = None,
    max_frames: int | None = None,
) -> Iterator[GTVideo]:
    index_path = index_file(root, split, subset)
    if not os.path.exists(index_path):
        raise FileNotFoundError(f"{index_path!r} does not exist: is {root!r} the OakInk root?")
    with open(index_path) as f:
        entries = json.load(f)
    categories = None if include_articulated else object_categories(root)
    groups: dict[tuple[str, int], list[list]] = defaultdict(list)
    for entry in entries:
        groups[(entry[0], int(entry[3]))].append(entry)
    produced = 0
    for (seq_id, view), members in sorted(groups.items()):
        obj_id, intent = seq_id.split("/")[0].split("_")[:2]
        if intent == HANDOVER and not include_handover:
            continue
        if categories is not None:
            if obj_id not in categories:
                raise ValueError(
                    f"OakInk sequence {seq_id!r}: object {obj_id} has no category folder under "
                    f"{os.path.join(root, SHAPE_FOLDER)!r}, so whether it is articulated is unknown; use the "
                    "OakInk-Shape release that matches the images, or pass --include-articulated to keep every object"
                )
            if categories[obj_id] in ARTICULATED_CATEGORIES:
                continue
        if limit is not None and produced >= limit:
            return
        produced += 1
        members.sort(key=lambda e: int(e[1]) * 1000 + int(e[2]))
        stride = frame_stride(len(members), max_frames)
        yield _video(root, seq_id, view, members[::stride], intent, joint_order, FPS / stride)


def _video(root, seq_id, view, members, intent, joint_order, fps) -> GTVideo:
    anno = os.path.join(root, "image", "anno")
    keys = ["__".join(str(x) for x in entry).replace("/", "__") for entry in members]
    quats, trans, joints = [], [], []
    for key in keys:
        transform = np.asarray(load_dataset_pickle(os.path.join(anno, "obj_transf", key + ".pkl")), np.float64)
        q, t = pose_to_quat_t(transform[:3, :3], transform[:3, 3])
        quats.append(q)
        trans.append(t)
        hand = np.asarray(load_dataset_pickle(os.path.join(anno, "hand_j", key + ".pkl")), np.float64)
        joints.append(hand[MANO_TO_OPENPOSE] if joint_order == "mano" else hand)
    cam = np.asarray(load_dataset_pickle(os.path.join(anno, "cam_intr", keys[0] + ".pkl")), np.float64)

    def frames():
        for entry in members:
            yield (
                read_rgb(os.path.join(root, "image", "stream_release_v2", seq_id, f"{VIEWS[view]}_{entry[2]}.png")),
                None,
                None,
            )

    count = len(members)
    return GTVideo(
        video_id=safe_id("oakink", seq_id, VIEWS[view].removesuffix("_color")),
        frames=frames(),
        fps=fps,
        intrinsics=(cam[0, 0], cam[1, 1], cam[0, 2], cam[1, 2]),
        prompt=f"{INTENTS.get(intent, 'use')} the object",
        quat_xyzw=np.array(quats),
        t_xyz_m=np.array(trans),
        pose_valid=np.ones(count, bool),
        joints_cam_m=np.array(joints),
        joints_valid=np.ones(count, bool),
        handedness="right",
    )
