"""The motion families of the ``diverse`` corpus: how a hand moves an object when it does not just carry it.

Real footage shows hands that tip, roll, push or turn an object in the hand; in each of these the
hand's rotation is not the object's, which is what the fusion must learn to notice. Each family returns
a ``Motion`` (world frames, z up, the table at z = 0) with its phase and contact labels:

- ``carry``: the classic script (approach, grasp, carry with slip, regrasp, release; ``motion.script``);
- ``tip``: the hand pushes an upright object over about the far edge of its base, the hand turning
  only a fraction of the object's turn;
- ``roll``: the hand rolls a ball or a lying can along the table (the object turns by distance / radius,
  the hand does not turn);
- ``push``: the hand slides the object along the table while it yaws (the hand turns less);
- ``turn_in_hand``: grasp, lift, then the object turns in the grasp about the fingers' axis while the
  wrist turns only a little, then release.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from workers.synth.hand import palm_centre_in_hand_frame
from workers.synth.motion import Motion, camera_path, script, smoothstep, transform

FAMILIES = ("carry", "tip", "roll", "push", "turn_in_hand")
UP = np.array([0.0, 0.0, 1.0])
PALM_SURFACE_IN_HAND = np.array([0.05, 0.0, 0.022])
"""The point of the palm that touches what the hand pushes (the palm box's face, plus a bone's radius)."""
OPEN_HAND = 0.15


def _rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    return Rotation.from_rotvec(angle_rad * axis / np.linalg.norm(axis)).as_matrix()


def pushing_hand(push: np.ndarray) -> np.ndarray:
    """Hand orientation with the palm facing ``push`` and the fingers pointing mostly up."""
    fingers = 0.75 * UP + 0.25 * push
    fingers /= np.linalg.norm(fingers)
    palm = push - (push @ fingers) * fingers
    palm /= np.linalg.norm(palm)
    return np.stack([fingers, np.cross(palm, fingers), palm], axis=1)


def _hand_at(rotation: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """The hand pose whose palm surface touches ``contact``."""
    return transform(rotation, contact - rotation @ PALM_SURFACE_IN_HAND)


def _phases(frames: int, bounds: tuple[float, float]) -> list[tuple[str, float]]:
    """Per frame (phase, progress in it) for approach / act / withdraw split at ``bounds``."""
    out = []
    for t in range(frames):
        f = t / max(1, frames - 1)
        if f < bounds[0]:
            out.append(("approach", f / bounds[0]))
        elif f < bounds[1]:
            out.append(("act", (f - bounds[0]) / (bounds[1] - bounds[0])))
        else:
            out.append(("withdraw", (f - bounds[1]) / (1.0 - bounds[1])))
    return out


def _contact_motion(
    rng,
    frames,
    moving_camera,
    object_at: Callable[[float], np.ndarray],
    contact_at: Callable[[float], np.ndarray],
    hand_turn: Callable[[float], np.ndarray],
    push: np.ndarray,
    act: str,
) -> Motion:
    """A hand that approaches, acts on the object through its palm (``object_at`` / ``contact_at`` /
    ``hand_turn`` of the act's progress s in [0, 1]) and withdraws."""
    rest = pushing_hand(push)
    back = -0.12 * push + np.array([0.0, 0.0, 0.05])
    world_hand, world_obj, closure, labels = [], [], [], []
    for phase, s in _phases(frames, (0.3, 0.75)):
        if phase == "approach":
            obj = object_at(0.0)
            hand = _hand_at(rest, contact_at(0.0) + (1.0 - smoothstep(s)) * back)
        elif phase == "act":
            obj = object_at(float(smoothstep(s)))
            hand = _hand_at(hand_turn(float(smoothstep(s))) @ rest, contact_at(float(smoothstep(s))))
        else:
            obj = object_at(1.0)
            hand = _hand_at(hand_turn(1.0) @ rest, contact_at(1.0) + smoothstep(s) * back)
        world_hand.append(hand)
        world_obj.append(obj)
        closure.append(OPEN_HAND)
        labels.append(act if phase == "act" else phase)
    cams = camera_path(rng, frames, object_at(0.5)[:3, 3] + np.array([0, 0, 0.04]), moving_camera)
    contact = np.array([label == act for label in labels])
    return Motion(np.stack(world_hand), np.array(closure), np.stack(world_obj), cams, labels, contact)


def _resting(rng, vertices, rest_height) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A random resting pose on the table and push direction: (push, start pose, the object's vertices in
    the world, each vertex's distance along the push)."""
    yaw, heading = rng.uniform(-np.pi, np.pi, 2)
    push = np.array([np.cos(heading), np.sin(heading), 0.0])
    start = transform(_rotation(UP, yaw), [rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), rest_height])
    world = vertices @ start[:3, :3].T + start[:3, 3]
    return push, start, world, (world - start[:3, 3]) @ push


def _rear_contact(start, world, along, push, height_share: float) -> np.ndarray:
    """The point (object frame, homogeneous) on the object's rear face, ``height_share`` of its top's height up."""
    point = start[:3, 3] + along.min() * push + UP * (height_share * world[:, 2].max())
    return np.linalg.inv(start) @ np.r_[point, 1.0]


def tip(rng, frames, vertices, rest_height, moving_camera) -> Motion:
    push, start, world, along = _resting(rng, vertices, rest_height)
    pivot = start[:3, 3] + along.max() * push
    pivot[2] = 0.0
    axis = np.cross(UP, push)
    angle = np.radians(rng.uniform(50.0, 90.0))
    contact_obj = _rear_contact(start, world, along, push, 0.5)
    follow = rng.uniform(0.0, 0.35)

    def object_at(s: float) -> np.ndarray:
        turn = transform(_rotation(axis, s * angle), [0, 0, 0])
        return transform(np.eye(3), pivot) @ turn @ transform(np.eye(3), -pivot) @ start

    return _contact_motion(
        rng,
        frames,
        moving_camera,
        object_at,
        lambda s: (object_at(s) @ contact_obj)[:3],
        lambda s: _rotation(axis, follow * s * angle),
        push,
        "tip",
    )


def roll(rng, frames, radius, lying, moving_camera) -> Motion:
    heading = rng.uniform(-np.pi, np.pi)
    push = np.array([np.cos(heading), np.sin(heading), 0.0])
    axis = np.cross(UP, push)
    upright = (
        Rotation.align_vectors([axis], [UP])[0].as_matrix() if lying else _rotation(UP, rng.uniform(-np.pi, np.pi))
    )
    centre = np.array([rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), radius])
    distance = rng.uniform(0.06, 0.14)
    offset = -0.8 * radius * push + 0.6 * radius * UP

    def object_at(s: float) -> np.ndarray:
        return transform(_rotation(axis, s * distance / radius) @ upright, centre + s * distance * push)

    return _contact_motion(
        rng, frames, moving_camera, object_at, lambda s: object_at(s)[:3, 3] + offset, lambda s: np.eye(3), push, "roll"
    )


def push_along(rng, frames, vertices, rest_height, moving_camera) -> Motion:
    push, start, world, along = _resting(rng, vertices, rest_height)
    contact_obj = _rear_contact(start, world, along, push, 0.1)
    distance = rng.uniform(0.05, 0.12)
    spin = np.radians(rng.uniform(15.0, 60.0)) * rng.choice([-1.0, 1.0])
    follow = rng.uniform(0.0, 0.5)

    def object_at(s: float) -> np.ndarray:
        return transform(_rotation(UP, s * spin) @ start[:3, :3], start[:3, 3] + s * distance * push)

    return _contact_motion(
        rng,
        frames,
        moving_camera,
        object_at,
        lambda s: (object_at(s) @ contact_obj)[:3],
        lambda s: _rotation(UP, follow * s * spin),
        push,
        "push",
    )


def turn_in_hand(rng, frames, rest_height, moving_camera) -> Motion:
    """Grasp from the side, lift, turn the object in the grasp about the fingers' axis, release."""
    yaw, approach = rng.uniform(-np.pi, np.pi, 2)
    start = transform(_rotation(UP, yaw), [rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), rest_height])
    towards = np.array([np.cos(approach), np.sin(approach), 0.0])
    grasp_rotation = np.stack([np.cross(UP, towards), UP, towards], axis=1)
    grip = rng.uniform(0.45, 0.65)
    hand_at_grasp = transform(grasp_rotation, start[:3, 3] - grasp_rotation @ palm_centre_in_hand_frame(grip))
    hand_obj = np.linalg.inv(hand_at_grasp) @ start
    lift = np.array([0.0, 0.0, rng.uniform(0.08, 0.15)])
    turn = np.radians(rng.uniform(40.0, 100.0)) * rng.choice([-1.0, 1.0])
    wrist = rng.uniform(0.0, 0.3)
    axis_in_hand = np.array([1.0, 0.0, 0.0])
    grasp_point = palm_centre_in_hand_frame(grip)
    world_hand, world_obj, closure, phases = [], [], [], []
    held = (hand_at_grasp, start)
    for t in range(frames):
        f = t / max(1, frames - 1)
        if f < 0.2:
            s = smoothstep(f / 0.2)
            hand = transform(
                grasp_rotation, hand_at_grasp[:3, 3] + (1 - s) * (-0.15 * towards + np.array([0, 0, 0.05]))
            )
            obj, g, phase = start, 0.05, "approach"
        elif f < 0.45:
            s = smoothstep((f - 0.2) / 0.25)
            hand = transform(grasp_rotation, hand_at_grasp[:3, 3] + s * lift)
            obj, g, phase = hand @ hand_obj, 0.05 + (grip - 0.05) * min(1.0, 2 * s), "carry"
        elif f < 0.85:
            s = smoothstep((f - 0.45) / 0.4)
            wrist_turn = transform(_rotation(grasp_rotation @ axis_in_hand, wrist * s * turn), [0, 0, 0])
            hand = transform(np.eye(3), hand_at_grasp[:3, 3] + lift) @ wrist_turn @ transform(grasp_rotation, [0, 0, 0])
            in_hand = transform(np.eye(3), grasp_point) @ transform(
                _rotation(axis_in_hand, (1 - wrist) * s * turn), [0, 0, 0]
            )
            obj = hand @ in_hand @ transform(np.eye(3), -grasp_point) @ hand_obj
            g, phase = grip - 0.1 * np.sin(np.pi * s), "turn_in_hand"
            held = (hand, obj)
        else:
            s = smoothstep((f - 0.85) / 0.15)
            hand = held[0].copy()
            hand[:3, 3] -= s * 0.1 * hand[:3, 2]
            obj, g, phase = held[1], grip * (1 - s), "release"
        world_hand.append(hand)
        world_obj.append(obj)
        closure.append(g)
        phases.append(phase)
    cams = camera_path(rng, frames, start[:3, 3] + np.array([0, 0, 0.08]), moving_camera)
    contact = np.array([p in ("carry", "turn_in_hand") for p in phases])
    return Motion(np.stack(world_hand), np.array(closure), np.stack(world_obj), cams, phases, contact)


def family_motion(
    family: str,
    rng: np.random.Generator,
    frames: int,
    vertices: np.ndarray,
    rest_height: float,
    radius: float,
    lying: bool,
    moving_camera: bool,
) -> Motion:
    """The motion of ``family`` for an object with mesh ``vertices`` (object frame), ``rest_height`` when upright."""
    if family == "carry":
        return script(rng, frames, rest_height, moving_camera)
    if family == "tip":
        return tip(rng, frames, vertices, rest_height, moving_camera)
    if family == "roll":
        return roll(rng, frames, radius, lying, moving_camera)
    if family == "push":
        return push_along(rng, frames, vertices, rest_height, moving_camera)
    if family == "turn_in_hand":
        return turn_in_hand(rng, frames, rest_height, moving_camera)
    raise ValueError(f"unknown motion family {family!r}; choose one of {FAMILIES}")
