"""Retargeting an object trajectory to end-effector targets:
``T_base_eef(t) = T_base_cam T_cam_obj(t) inv(T_eef_obj)``.

The camera placement ``T_base_cam`` puts the trajectory's first position at a chosen point of the
Panda's workspace, looking along the base's +x axis and pitched down (a person filming a table
from the front), and scales positions down when the path would leave a ball of ``max_extent_m``
(monocular point maps are metric only up to an unknown scale). The grasp offset ``T_eef_obj`` is
chosen among candidates whose first end-effector pose is a comfortable top-down grasp (spun about
the vertical, tilted forward or back), keeping the one that stays reachable and maximises the
minimum manipulability along the whole trajectory (the paper's suggestion for automating its
hand-picked offsets).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

TOP_DOWN = np.diag([1.0, -1.0, -1.0])  # gripper z pointing down, x along the base's +x


@dataclass(frozen=True)
class Placement:
    rotation: np.ndarray  # R_base_cam
    translation: np.ndarray  # t_base_cam
    scale: float


def camera_rotation(pitch_deg: float) -> np.ndarray:
    """R_base_cam of an OpenCV camera looking along base +x, pitched down by ``pitch_deg``."""
    p = np.radians(pitch_deg)
    forward = np.array([np.cos(p), 0.0, -np.sin(p)])
    right = np.array([0.0, -1.0, 0.0])
    down = np.cross(forward, right)
    return np.stack([right, down, forward], axis=1)


def place_camera(
    t_cam_obj: np.ndarray, start_point: np.ndarray, pitch_deg: float, max_extent_m: float, scale: float | None = None
) -> Placement:
    rotation = camera_rotation(pitch_deg)
    if scale is None:
        extent = float(np.linalg.norm(t_cam_obj - t_cam_obj[0], axis=1).max())
        scale = min(1.0, max_extent_m / extent) if extent > 0 else 1.0
    translation = np.asarray(start_point, np.float64) - rotation @ (scale * t_cam_obj[0])
    return Placement(rotation, translation, float(scale))


def object_in_base(placement: Placement, r_cam_obj: np.ndarray, t_cam_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = placement.rotation @ r_cam_obj
    t = (placement.scale * t_cam_obj) @ placement.rotation.T + placement.translation
    return r, t


def eef_targets(r_base_obj: np.ndarray, t_base_obj: np.ndarray, r_eef_obj: np.ndarray, t_eef_obj: np.ndarray):
    """T_base_obj inv(T_eef_obj) per frame: (positions (T, 3), rotations (T, 3, 3))."""
    rotations = r_base_obj @ r_eef_obj.T
    positions = t_base_obj - rotations @ t_eef_obj
    return positions, rotations


def grasp_candidates(r_base_obj0: np.ndarray, spins: int, tilts_deg: tuple[float, ...]) -> list[np.ndarray]:
    """Candidate R_eef_obj: the first end-effector rotation is top-down, spun and tilted."""
    out = []
    for spin in np.arange(spins) * 2 * np.pi / spins:
        for tilt in tilts_deg:
            r_base_eef0 = (
                Rotation.from_euler("z", spin).as_matrix()
                @ Rotation.from_euler("y", np.radians(tilt)).as_matrix()
                @ TOP_DOWN
            )
            out.append(r_base_eef0.T @ r_base_obj0)
    return out
