"""Helpers the dataset loaders share: YCB names, joint-order maps, frame conversions, image reading."""

from __future__ import annotations

import math
import pickle
import re

import numpy as np

from workers.geometry.rotations import matrix_to_quat

OPENCV_FROM_OPENGL = np.diag([1.0, -1.0, -1.0])
"""Flips y and z: maps OpenGL camera coordinates (y up, looking down -z) to OpenCV (y down, +z forward)."""

MANO_TO_OPENPOSE = np.array([0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20])
"""``openpose = mano[MANO_TO_OPENPOSE]`` for 21 joints in MANO order with tips appended
(wrist, index 1-3, middle 1-3, little 1-3, ring 1-3, thumb 1-3, tips thumb..little)."""

YCB_CLASSES = {
    1: "002_master_chef_can",
    2: "003_cracker_box",
    3: "004_sugar_box",
    4: "005_tomato_soup_can",
    5: "006_mustard_bottle",
    6: "007_tuna_fish_can",
    7: "008_pudding_box",
    8: "009_gelatin_box",
    9: "010_potted_meat_can",
    10: "011_banana",
    11: "019_pitcher_base",
    12: "021_bleach_cleanser",
    13: "024_bowl",
    14: "025_mug",
    15: "035_power_drill",
    16: "036_wood_block",
    17: "037_scissors",
    18: "040_large_marker",
    19: "051_large_clamp",
    20: "052_extra_large_clamp",
    21: "061_foam_brick",
}


def object_prompt(ycb_name: str) -> str:
    """``"006_mustard_bottle"`` -> ``"pick up the mustard bottle"``."""
    words = re.sub(r"^\d+_", "", ycb_name).replace("_", " ").strip()
    return f"pick up the {words}"


PAPER_MAX_FRAMES = 300
"""The paper's appendix: "sequences exceeding 300 frames are subjected to uniform temporal subsampling"."""


def frame_stride(frames: int, max_frames: int | None) -> int:
    """Keep every ``stride``-th frame so that at most ``max_frames`` remain (None or 0: keep them all).

    A whole-number stride is our reading of the paper's uniform subsampling: the clip keeps a constant
    frame rate (the dataset's divided by the stride), which every later stage and the exports rely on,
    where resampling to exactly ``max_frames`` would leave uneven steps between frames."""
    if not max_frames or frames <= max_frames:
        return 1
    return math.ceil(frames / max_frames)


def pose_to_quat_t(rotation: np.ndarray, translation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return matrix_to_quat(np.asarray(rotation, np.float64)), np.asarray(translation, np.float64).reshape(3)


def read_rgb(path: str) -> np.ndarray:
    import cv2

    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise FileNotFoundError(f"cannot read image {path!r}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_image_raw(path: str) -> np.ndarray:
    import cv2

    image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FileNotFoundError(f"cannot read image {path!r}")
    return image


ALLOWED_PICKLE_GLOBALS = {
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("builtins", "set"),
    ("builtins", "frozenset"),
    ("builtins", "complex"),
    ("collections", "OrderedDict"),
    ("_codecs", "encode"),  # numpy's protocol-2 pickles rebuild their byte buffers with it; it runs nothing
}
"""What an annotation pickle may name: numpy arrays and scalars and plain containers, nothing that runs code."""


class _AnnotationUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) not in ALLOWED_PICKLE_GLOBALS:
            raise pickle.UnpicklingError(
                f"refusing to load {module}.{name}: annotation files hold only arrays and numbers"
            )
        return super().find_class(module, name)


def load_dataset_pickle(path: str):
    """Read an annotation pickle shipped by a dataset (HO-3D's are Python 2 pickles, hence latin1), allowing only
    numpy arrays, numbers and plain containers: a pickle that names anything else (code) is refused."""
    with open(path, "rb") as f:
        try:
            return _AnnotationUnpickler(f, encoding="latin1").load()
        except pickle.UnpicklingError as exc:
            raise ValueError(
                f"{path}: not a plain annotation file ({exc}); check that the dataset copy is genuine"
            ) from None


def safe_id(*parts: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", "_".join(parts)).strip("._-")
