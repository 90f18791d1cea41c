"""The 21 hand joints of MANO parameters (pose, shape, translation), from a MANO model file.

Datasets that annotate hands as MANO parameters (HOI4D) need the hand model to give joints. MANO's
licence forbids shipping it: the user downloads ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl`` and passes their
folder. This is MANO's forward pass in numpy, as manopth computes it with ``use_pca=False`` and
``flat_hand_mean=True`` (the setting HOI4D's instructions use): shape blend, joint regression, pose blend
over the 15 finger joints' rotations, the kinematic chain, linear blend skinning; the 16 joints of the chain
plus the five fingertip vertices, in metres, in MANO order with the tips appended (``MANO_TO_OPENPOSE``
reorders them).

Model files: the chumpy-free pickle (as ``smplx`` reads it; smplx's ``tools/clean_ch.py`` converts the
original) holding ``v_template`` (778, 3), ``shapedirs`` (778, 3, 10), ``posedirs`` (778, 3, 135),
``J_regressor`` (16, 778, dense or scipy sparse), ``weights`` (778, 16) and ``kintree_table`` (2, 16).
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

FINGERTIP_VERTICES = (745, 317, 444, 556, 673)
"""Thumb, index, middle, ring and little fingertips on MANO's mesh (manopth's choice)."""

_SPARSE_CLASSES = {
    ("scipy.sparse._csc", "csc_matrix"),
    ("scipy.sparse.csc", "csc_matrix"),
    ("scipy.sparse._csr", "csr_matrix"),
    ("scipy.sparse.csr", "csr_matrix"),
}


@dataclass(frozen=True)
class ManoModel:
    v_template: np.ndarray  # (778, 3)
    shapedirs: np.ndarray  # (778, 3, 10)
    posedirs: np.ndarray  # (778, 3, 135)
    j_regressor: np.ndarray  # (16, 778)
    weights: np.ndarray  # (778, 16)
    parents: np.ndarray  # (16,) parent joint of each joint, -1 for the wrist


class _ModelUnpickler(pickle.Unpickler):
    """Arrays, numbers, containers and scipy's sparse matrices; chumpy objects are refused with what to do."""

    def find_class(self, module: str, name: str):
        from workers.datasets.common import ALLOWED_PICKLE_GLOBALS

        if module.startswith("chumpy"):
            raise pickle.UnpicklingError(
                "it holds chumpy objects (the original MANO release); convert it to the chumpy-free pickle "
                "with smplx's tools/clean_ch.py"
            )
        if (module, name) not in ALLOWED_PICKLE_GLOBALS | _SPARSE_CLASSES:
            raise pickle.UnpicklingError(f"refusing to load {module}.{name}: a MANO model holds only arrays")
        return super().find_class(module, name)


def load_mano(folder: str, side: str = "right") -> ManoModel:
    """The MANO model of ``side`` from ``folder`` (``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl``)."""
    path = os.path.join(folder, f"MANO_{side.upper()}.pkl")
    if not os.path.isfile(path):
        raise FileNotFoundError(
            f"{path!r} does not exist: download MANO (mano.is.tue.mpg.de, under its licence) and pass the folder "
            "holding MANO_RIGHT.pkl and MANO_LEFT.pkl"
        )
    try:
        with open(path, "rb") as f:
            raw = _ModelUnpickler(f, encoding="latin1").load()
    except pickle.UnpicklingError as exc:
        raise ValueError(f"{path}: cannot read this MANO model: {exc}") from None
    required = ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table")
    if not isinstance(raw, dict) or (missing := [k for k in required if k not in raw]):
        found = "not a dictionary" if not isinstance(raw, dict) else f"it lacks {', '.join(missing)}"
        raise ValueError(f"{path}: not a MANO model ({found})")
    regressor = raw["J_regressor"]
    regressor = regressor.toarray() if hasattr(regressor, "toarray") else np.asarray(regressor)
    parents = np.asarray(raw["kintree_table"], np.int64)[0].copy()
    parents[0] = -1
    model = ManoModel(
        v_template=np.asarray(raw["v_template"], np.float64),
        shapedirs=np.asarray(raw["shapedirs"], np.float64),
        posedirs=np.asarray(raw["posedirs"], np.float64),
        j_regressor=np.asarray(regressor, np.float64),
        weights=np.asarray(raw["weights"], np.float64),
        parents=parents,
    )
    if model.v_template.shape != (778, 3) or model.j_regressor.shape != (16, 778):
        raise ValueError(
            f"{path}: not a MANO model (vertices {model.v_template.shape}, joints {model.j_regressor.shape})"
        )
    return model


def mano_joints(model: ManoModel, pose: np.ndarray, betas: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(21, 3) joints in metres (MANO order, tips appended) for ``pose`` (48: the wrist's and the 15 finger
    joints' axis-angle, flat hand mean), ``betas`` (10) and ``trans`` (3, added to every joint)."""
    rotations = Rotation.from_rotvec(np.asarray(pose, np.float64).reshape(16, 3)).as_matrix()
    shaped = model.v_template + model.shapedirs @ np.asarray(betas, np.float64)
    rest = model.j_regressor @ shaped
    posed = shaped + model.posedirs @ (rotations[1:] - np.eye(3)).reshape(-1)
    world = np.zeros((16, 4, 4))
    for k in range(16):
        local = np.eye(4)
        local[:3, :3] = rotations[k]
        parent = model.parents[k]
        local[:3, 3] = rest[k] - (rest[parent] if parent >= 0 else 0.0)
        world[k] = local if parent < 0 else world[parent] @ local
    joints = world[:, :3, 3]
    skinning = world.copy()
    skinning[:, :3, 3] -= np.einsum("kij,kj->ki", world[:, :3, :3], rest)  # relative to the rest pose
    blended = np.einsum("vk,kij->vij", model.weights[list(FINGERTIP_VERTICES)], skinning)
    tips = np.einsum("vij,vj->vi", blended[:, :3, :3], posed[list(FINGERTIP_VERTICES)]) + blended[:, :3, 3]
    return np.concatenate([joints, tips]) + np.asarray(trans, np.float64)
