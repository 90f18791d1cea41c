"""The motion script of one clip: where the hand, its fingers, the object and the camera are each frame.

Phases (fractions of the clip): approach (hand moves, object still), grasp (fingers close),
carry (object rigid with the palm plus a slowly growing slip, lifted and turned by tens of degrees
per second), regrasp (the hand turns around the object while the fingers loosen and tighten
again), release (the object is set down, the hand opens and withdraws). Frames are 4 x 4
world-frame transforms; the world is z-up with the table at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from workers.synth.hand import palm_centre_in_hand_frame

PHASES = (("approach", 0.20), ("grasp", 0.35), ("carry", 0.70), ("regrasp", 0.85), ("release", 1.0))
IN_CONTACT = {"grasp", "carry", "regrasp"}


@dataclass(frozen=True)
class Motion:
    world_hand: np.ndarray  # (T, 4, 4)
    closure: np.ndarray  # (T,)
    world_obj: np.ndarray  # (T, 4, 4)
    world_cam: np.ndarray  # (T, 4, 4), OpenCV camera axes (x right, y down, z forward)
    phase: list[str]
    contact: np.ndarray  # (T,) bool


def transform(rotation: np.ndarray, translation) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def smoothstep(x: np.ndarray | float) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World pose of an OpenCV camera at ``eye`` looking at ``target`` with the world's z up."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return transform(np.stack([right, down, forward], axis=1), eye)


def phase_at(fraction: float) -> str:
    return next(name for name, end in PHASES if fraction < end or end == 1.0)


def script(rng: np.random.Generator, frames: int, rest_height: float, moving_camera: bool) -> Motion:
    """A random but reproducible motion for a clip of ``frames`` frames."""
    yaw = rng.uniform(-np.pi, np.pi)
    object_start = transform(
        Rotation.from_euler("z", yaw).as_matrix(), [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rest_height]
    )
    approach_dir = rng.uniform(-np.pi, np.pi)
    towards_object = np.array([np.cos(approach_dir), np.sin(approach_dir), 0.0])
    hand_y = np.array([0.0, 0.0, 1.0])
    hand_z = towards_object
    hand_x = np.cross(hand_y, hand_z)
    grasp_rotation = np.stack([hand_x, hand_y, hand_z], axis=1)
    grasp_closure = rng.uniform(0.45, 0.65)
    palm = palm_centre_in_hand_frame(grasp_closure)
    hand_at_grasp = transform(grasp_rotation, object_start[:3, 3] - grasp_rotation @ palm)
    hand_obj = np.linalg.inv(hand_at_grasp) @ object_start
    lift = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.08, 0.08), rng.uniform(0.10, 0.20)])
    turn_axis = rng.normal(size=3)
    turn_axis /= np.linalg.norm(turn_axis)
    turn_deg = rng.uniform(60.0, 150.0) * rng.choice([-1.0, 1.0])
    slip_axis = rng.normal(size=3)
    slip_axis /= np.linalg.norm(slip_axis)
    slip_deg = rng.uniform(2.0, 6.0)
    regrasp_deg = rng.uniform(15.0, 35.0) * rng.choice([-1.0, 1.0])

    world_hand: list[np.ndarray] = []
    world_obj: list[np.ndarray] = []
    closure: list[float] = []
    phases: list[str] = []
    carried = object_start
    regrasped: tuple[np.ndarray, np.ndarray] | None = None
    for t in range(frames):
        f = t / max(1, frames - 1)
        phase = phase_at(f)
        if phase == "approach":
            s = smoothstep(f / 0.20)
            retreat = (1 - s) * (-0.16 * towards_object + np.array([0, 0, 0.06]))
            hand = transform(grasp_rotation, hand_at_grasp[:3, 3] + retreat)
            obj, g = object_start, 0.05
        elif phase == "grasp":
            hand, obj = hand_at_grasp, object_start
            g = 0.05 + (grasp_closure - 0.05) * smoothstep((f - 0.20) / 0.15)
        elif phase == "carry":
            s = smoothstep((f - 0.35) / 0.35)
            turn = Rotation.from_rotvec(np.radians(turn_deg * s) * turn_axis).as_matrix()
            centre = object_start[:3, 3] + s * lift
            obj_rigid = transform(turn @ object_start[:3, :3], centre)
            hand = obj_rigid @ np.linalg.inv(hand_obj)
            slip = transform(Rotation.from_rotvec(np.radians(slip_deg * s) * slip_axis).as_matrix(), [0, 0, 0])
            obj = hand @ hand_obj @ slip
            carried, g = obj, grasp_closure
        elif phase == "regrasp":
            s = smoothstep((f - 0.70) / 0.15)
            obj = carried @ transform(Rotation.from_euler("z", 10.0 * s, degrees=True).as_matrix(), [0, 0, 0])
            around = Rotation.from_rotvec(np.radians(regrasp_deg * s) * obj[:3, 2]).as_matrix()
            offset = np.linalg.inv(hand_obj)
            hand = transform(around, [0, 0, 0]) @ transform(obj[:3, :3], [0, 0, 0]) @ offset
            hand[:3, 3] += obj[:3, 3]
            g = grasp_closure - 0.25 * np.sin(np.pi * s)
            regrasped = (obj, hand)
        else:
            s = smoothstep((f - 0.85) / 0.15)
            obj_end, hand_end = regrasped or (carried, carried @ np.linalg.inv(hand_obj))
            down = min(1.0, 2 * s)
            obj = obj_end.copy()
            obj[2, 3] = obj_end[2, 3] + down * (rest_height - obj_end[2, 3]) * 0.6
            hand = obj @ np.linalg.inv(obj_end) @ hand_end
            away = max(0.0, 2 * s - 1)
            hand = hand.copy()
            hand[:3, 3] += away * (-0.12 * hand[:3, 2] + np.array([0, 0, 0.05]))
            g = grasp_closure * (1 - away)
        world_hand.append(hand)
        world_obj.append(obj)
        closure.append(g)
        phases.append(phase)

    cams = camera_path(rng, frames, object_start[:3, 3] + np.array([0, 0, 0.08]), moving_camera)
    contact = np.array([p in IN_CONTACT for p in phases])
    return Motion(np.stack(world_hand), np.array(closure), np.stack(world_obj), cams, phases, contact)


def camera_path(rng: np.random.Generator, frames: int, target: np.ndarray, moving: bool) -> np.ndarray:
    """(T, 4, 4) camera poses looking at ``target`` from 0.35-0.6 m, 15-55 degrees up; orbiting when ``moving``."""
    distance = rng.uniform(0.35, 0.6)
    elevation = np.radians(rng.uniform(15.0, 55.0))
    azimuth = rng.uniform(-np.pi, np.pi)
    orbit = np.radians(rng.uniform(8.0, 20.0)) * rng.choice([-1.0, 1.0]) if moving else 0.0
    cams = []
    for t in range(frames):
        a = azimuth + orbit * t / max(1, frames - 1)
        eye = target + distance * np.array(
            [np.cos(elevation) * np.cos(a), np.cos(elevation) * np.sin(a), np.sin(elevation)]
        )
        cams.append(look_at(eye, target))
    return np.stack(cams)
