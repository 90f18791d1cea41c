"""Render one synthetic clip with MuJoCo (offscreen; OSMesa on CPU) and hand it over with its ground truth.

Per frame: RGB, depth (metres along the optical axis), a label image (0 background, 1 object,
2 hand) and the fraction of the object's pixels the hand leaves visible (from a second, hand-free
segmentation render). Ground truth: ``T_cam_obj``, the 21 joints in camera metres, the camera's
world pose (it may orbit slowly), the phase and contact labels, and the object mesh.

Two varieties: ``classic`` (the seven objects of ``objects.SHAPES``, a right hand, the carry script of
``motion``; a seed's bytes never change) and ``diverse`` (procedural objects, the motion families of
``motions``: tipping, rolling, pushing, turning in the hand, carrying; left and right hands; a still
distractor object in half the clips), drawn from their own random stream.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from workers.datasets.gt_corpus import GTVideo
from workers.synth.hand import BONES, joints_in_hand_frame
from workers.synth.motion import Motion, script, transform
from workers.synth.motions import FAMILIES as MOTION_FAMILIES
from workers.synth.motions import family_motion
from workers.synth.objects import SHAPES, Shape, bottom_offset, random_shape, shape_mesh
from workers.synth.scene import HAND_GROUP, OBJECT_GROUP, Look, build_mjcf, random_look

MJ_FROM_CV = np.diag([1.0, -1.0, -1.0])
"""MuJoCo cameras look down their -z with y up; OpenCV's look down +z with y down."""


@dataclass(frozen=True)
class ClipSpec:
    seed: int
    index: int
    frames: int = 48
    width: int = 320
    height: int = 240
    fps: float = 24.0
    moving_camera_probability: float = 0.5
    variety: str = "classic"

    def __post_init__(self):
        if self.width % 2 or self.height % 2 or self.width < 16 or self.height < 16:
            raise ValueError(f"frame size must be even and at least 16x16, got {self.width}x{self.height}")
        if self.frames < 2:
            raise ValueError(f"a clip needs at least 2 frames, got {self.frames}")
        if self.variety not in VARIETIES:
            raise ValueError(f"variety must be one of {VARIETIES}, got {self.variety!r}")


@dataclass(frozen=True)
class Scene:
    """Everything needed to render a clip, decided up front from the seed."""

    spec: ClipSpec
    shape: Shape
    look: Look
    fovy_deg: float
    motion: Motion
    joints_world: np.ndarray  # (T, 21, 3)
    left_hand: bool = False
    distractor: tuple[Shape, np.ndarray] | None = None
    motion_family: str = "carry"


def _bone_pose(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and wxyz quaternion of a capsule (along its z) from joint ``a`` to joint ``b``."""
    direction = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    rotation, _ = Rotation.align_vectors([direction], [[0.0, 0.0, 1.0]])
    return (a + b) / 2, rotation.as_quat(scalar_first=True)


def _wxyz(matrix: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(matrix).as_quat(scalar_first=True)


def render_scene(scene: Scene) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """Per frame: RGB (H, W, 3) uint8, depth (H, W) metres, labels (H, W) uint8, visible fraction."""
    from workers.mujoco_gl import import_mujoco

    mujoco = import_mujoco()

    spec, motion = scene.spec, scene.motion
    model = mujoco.MjModel.from_xml_string(
        build_mjcf(scene.shape, scene.look, spec.width, spec.height, scene.fovy_deg, scene.left_hand, scene.distractor)
    )
    data = mujoco.MjData(model)
    object_body, palm_body = model.body("object").mocapid[0], model.body("palm").mocapid[0]
    bone_bodies = [model.body(f"bone{k}").mocapid[0] for k in range(len(BONES))]
    group_of_geom = model.geom_group.copy()
    without_hand = mujoco.MjvOption()
    without_hand.geomgroup[HAND_GROUP] = 0
    renderer = mujoco.Renderer(model, spec.height, spec.width)
    try:
        for t in range(spec.frames):
            data.mocap_pos[object_body] = motion.world_obj[t][:3, 3]
            data.mocap_quat[object_body] = _wxyz(motion.world_obj[t][:3, :3])
            data.mocap_pos[palm_body] = motion.world_hand[t][:3, 3]
            data.mocap_quat[palm_body] = _wxyz(motion.world_hand[t][:3, :3])
            for k, (a, b) in enumerate(BONES):
                data.mocap_pos[bone_bodies[k]], data.mocap_quat[bone_bodies[k]] = _bone_pose(
                    scene.joints_world[t][a], scene.joints_world[t][b]
                )
            model.cam_pos[0] = motion.world_cam[t][:3, 3]
            model.cam_quat[0] = _wxyz(motion.world_cam[t][:3, :3] @ MJ_FROM_CV)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="cam")
            rgb = renderer.render().copy()
            renderer.enable_depth_rendering()
            depth = renderer.render().copy()
            renderer.disable_depth_rendering()
            renderer.enable_segmentation_rendering()
            geom_ids = renderer.render()[:, :, 0].copy()
            renderer.update_scene(data, camera="cam", scene_option=without_hand)
            unoccluded = renderer.render()[:, :, 0].copy()
            renderer.disable_segmentation_rendering()
            groups = np.where(geom_ids >= 0, group_of_geom[np.maximum(geom_ids, 0)], -1)
            labels = np.where(groups == OBJECT_GROUP, 1, np.where(groups == HAND_GROUP, 2, 0)).astype(np.uint8)
            alone = np.count_nonzero((unoccluded >= 0) & (group_of_geom[np.maximum(unoccluded, 0)] == OBJECT_GROUP))
            depth[geom_ids < 0] = 0.0
            yield rgb, depth, labels, (np.count_nonzero(labels == 1) / alone if alone else 0.0)
    finally:
        renderer.close()


def classic_scene(spec: ClipSpec) -> tuple[Shape, Look, float, Motion, bool, tuple[Shape, np.ndarray] | None, str]:
    rng = np.random.default_rng([spec.seed, spec.index])
    shape = SHAPES[list(SHAPES)[int(rng.integers(len(SHAPES)))]]
    look = random_look(rng)
    fovy = float(rng.uniform(45.0, 65.0))
    motion = script(rng, spec.frames, bottom_offset(shape), bool(rng.uniform() < spec.moving_camera_probability))
    return shape, look, fovy, motion, False, None, "carry"


def diverse_scene(spec: ClipSpec) -> tuple[Shape, Look, float, Motion, bool, tuple[Shape, np.ndarray] | None, str]:
    rng = np.random.default_rng([spec.seed, spec.index, 1])
    family = MOTION_FAMILIES[int(rng.integers(len(MOTION_FAMILIES)))]
    shape = random_shape(rng, OBJECTS_FOR[family])
    look = random_look(rng)
    fovy = float(rng.uniform(45.0, 65.0))
    left_hand = bool(rng.uniform() < 0.5)
    moving = bool(rng.uniform() < spec.moving_camera_probability)
    vertices, _ = shape_mesh(shape)
    lying = family == "roll" and shape.parts[0].kind == "cylinder"
    radius = float(shape.parts[0].size[0])
    motion = family_motion(family, rng, spec.frames, vertices, bottom_offset(shape), radius, lying, moving)
    distractor = None
    if rng.uniform() < 0.5:
        other = random_shape(rng)
        heading = rng.uniform(-np.pi, np.pi)
        place = motion.world_obj[0][:3, 3] + rng.uniform(0.12, 0.2) * np.array([np.cos(heading), np.sin(heading), 0.0])
        place[2] = bottom_offset(other)
        distractor = (other, transform(Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix(), place))
    return shape, look, fovy, motion, left_hand, distractor, family


VARIETIES = ("classic", "diverse")
OBJECTS_FOR = {
    "carry": ("box", "can", "bottle", "ball", "mug", "block"),
    "tip": ("box", "can", "bottle", "mug", "block"),
    "roll": ("ball", "can"),
    "push": ("box", "can", "bottle", "mug", "block"),
    "turn_in_hand": ("box", "can", "bottle", "ball", "mug", "block"),
}
"""The object families each motion suits (a ball rolls rather than tips)."""
MIRROR = np.diag([1.0, -1.0, 1.0])
"""A left hand is a right hand mirrored across its xz plane (the thumb on the other side)."""


def render_clip(spec: ClipSpec) -> GTVideo:
    """The clip ``spec.index`` of the corpus with seed ``spec.seed``; frames render when first read."""
    shape, look, fovy, motion, left_hand, distractor, family = (
        diverse_scene if spec.variety == "diverse" else classic_scene
    )(spec)
    fy = (spec.height / 2) / math.tan(math.radians(fovy) / 2)
    intrinsics = (fy, fy, (spec.width - 1) / 2, (spec.height - 1) / 2)
    cam_from_world = np.linalg.inv(motion.world_cam)
    cam_obj = cam_from_world @ motion.world_obj
    side = MIRROR if left_hand else np.eye(3)
    joints_world = np.stack(
        [
            (hand[:3, :3] @ side @ joints_in_hand_frame(g).T).T + hand[:3, 3]
            for hand, g in zip(motion.world_hand, motion.closure)
        ]
    )
    joints_cam = np.einsum("tij,tkj->tki", cam_from_world[:, :3, :3], joints_world) + cam_from_world[:, None, :3, 3]
    scene = Scene(spec, shape, look, fovy, motion, joints_world, left_hand, distractor, family)
    visible = np.zeros(spec.frames)

    def frames() -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        for t, (rgb, depth, labels, fraction) in enumerate(render_scene(scene)):
            visible[t] = fraction
            yield rgb, depth, labels

    return GTVideo(
        video_id=f"synth_{spec.seed:03d}_{spec.index:03d}",
        frames=frames(),
        fps=spec.fps,
        intrinsics=intrinsics,
        prompt=shape.prompt,
        quat_xyzw=Rotation.from_matrix(cam_obj[:, :3, :3]).as_quat(),
        t_xyz_m=cam_obj[:, :3, 3],
        pose_valid=np.ones(spec.frames, bool),
        joints_cam_m=joints_cam,
        joints_valid=np.ones(spec.frames, bool),
        handedness="left" if left_hand else "right",
        depth_scale_m=1e-4,
        extra_pose_columns={
            "visible_fraction": visible,
            "phase": np.array(motion.phase),
            "contact": motion.contact,
            "cam_quat_xyzw": Rotation.from_matrix(motion.world_cam[:, :3, :3]).as_quat(),
            "cam_t_xyz_m": motion.world_cam[:, :3, 3],
            "shape": np.array([shape.name] * spec.frames),
            **({"motion": np.array([family] * spec.frames)} if spec.variety == "diverse" else {}),
        },
        mesh=shape_mesh(shape),
    )
