"""The MuJoCo scene of one synthetic clip: table, lights, camera, a held object and a capsule hand.

Everything moves kinematically through mocap bodies (no physics), so the ground truth is exact:
the object and each of the hand's 20 bones and its palm are mocap bodies posed every frame.
Geom groups: 0 scene, 1 object, 2 hand (a hand-free render measures the object's visibility).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workers.synth.hand import BONES, joints_in_hand_frame
from workers.synth.objects import Shape

OBJECT_GROUP, HAND_GROUP = 1, 2
BONE_RADIUS_M = 0.0085
PALM_HALF_EXTENTS_M = (0.040, 0.030, 0.011)
PALM_CENTRE_IN_HAND = (0.050, -0.004, 0.002)


@dataclass(frozen=True)
class Look:
    """Colours and textures of one clip."""

    table_rgb: tuple[tuple[float, float, float], tuple[float, float, float]]
    object_rgb: tuple[tuple[float, float, float], tuple[float, float, float]]
    skin_rgb: tuple[float, float, float]
    light_dir: tuple[float, float, float]


def random_look(rng: np.random.Generator) -> Look:
    def colour(low=0.1, high=0.9):
        return tuple(float(v) for v in rng.uniform(low, high, size=3))

    skin = (float(rng.uniform(0.55, 0.95)), float(rng.uniform(0.40, 0.70)), float(rng.uniform(0.30, 0.55)))
    light = rng.normal(size=3) * [0.4, 0.4, 0.2] + [0, 0, -1]
    return Look(
        (colour(), colour()), (colour(), colour()), skin, tuple(float(v) for v in light / np.linalg.norm(light))
    )


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def bone_half_lengths() -> list[float]:
    """Bones are rigid: their lengths do not depend on the grasp closure."""
    joints = joints_in_hand_frame(0.0)
    return [float(np.linalg.norm(joints[b] - joints[a]) / 2) for a, b in BONES]


def build_mjcf(
    shape: Shape,
    look: Look,
    width: int,
    height: int,
    fovy_deg: float,
    left_hand: bool = False,
    distractor: tuple[Shape, np.ndarray] | None = None,
) -> str:
    """The scene's MJCF; ``left_hand`` mirrors the palm, ``distractor`` adds a still second object (pose 4 x 4)
    that belongs to the scene, not to the object."""
    from scipy.spatial.transform import Rotation

    from workers.synth.objects import part_matrix

    object_material = "object_textured" if shape.textured else "object_flat"
    object_geoms = []
    for part in shape.parts:
        transform = part_matrix(part)
        quat_wxyz = Rotation.from_matrix(transform[:3, :3]).as_quat(scalar_first=True)
        size = part.size
        object_geoms.append(
            f'<geom type="{part.kind}" size="{_fmt(size)}" pos="{_fmt(transform[:3, 3])}" quat="{_fmt(quat_wxyz)}" '
            f'material="{object_material}" group="{OBJECT_GROUP}" contype="0" conaffinity="0"/>'
        )
    bones = "\n".join(
        f'<body name="bone{k}" mocap="true"><geom type="capsule" size="{BONE_RADIUS_M} {half:.6g}" material="skin" '
        f'group="{HAND_GROUP}" contype="0" conaffinity="0"/></body>'
        for k, half in enumerate(bone_half_lengths())
    )
    (t1, t2), (o1, o2) = look.table_rgb, look.object_rgb
    palm_centre = np.array(PALM_CENTRE_IN_HAND) * ([1.0, -1.0, 1.0] if left_hand else 1.0)
    still = ""
    if distractor is not None:
        other, pose = distractor
        geoms = "".join(
            f'<geom type="{part.kind}" size="{_fmt(part.size)}" pos="{_fmt(part_matrix(part)[:3, 3])}" '
            f'quat="{_fmt(Rotation.from_matrix(part_matrix(part)[:3, :3]).as_quat(scalar_first=True))}" '
            f'rgba="{_fmt(o2)} 1" group="0" contype="0" conaffinity="0"/>'
            for part in other.parts
        )
        still = (
            f'<body name="distractor" pos="{_fmt(pose[:3, 3])}" '
            f'quat="{_fmt(Rotation.from_matrix(pose[:3, :3]).as_quat(scalar_first=True))}">{geoms}</body>'
        )
    return f"""
<mujoco model="compose_synth">
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <asset>
    <texture name="table" type="2d" builtin="checker" rgb1="{_fmt(t1)}" rgb2="{_fmt(t2)}" width="256" height="256"/>
    <material name="table" texture="table" texrepeat="8 8" reflectance="0"/>
    <texture name="object" type="cube" builtin="checker" rgb1="{_fmt(o1)}" rgb2="{_fmt(o2)}" width="64" height="64" mark="cross" markrgb="1 1 1"/>
    <material name="object_textured" texture="object" texuniform="true" texrepeat="6 6"/>
    <material name="object_flat" rgba="{_fmt(o1)} 1"/>
    <material name="skin" rgba="{_fmt(look.skin_rgb)} 1" specular="0.1"/>
  </asset>
  <worldbody>
    <light directional="true" dir="{_fmt(look.light_dir)}" diffuse="0.6 0.6 0.6" castshadow="true"/>
    <geom name="table" type="plane" size="1.5 1.5 0.01" material="table" group="0" contype="0" conaffinity="0"/>
    <camera name="cam" pos="0 -1 0.5" fovy="{fovy_deg:.6g}"/>
    <body name="object" mocap="true">
      {chr(10).join(object_geoms)}
    </body>
    <body name="palm" mocap="true">
      <geom type="box" size="{_fmt(PALM_HALF_EXTENTS_M)}" pos="{_fmt(palm_centre)}" material="skin" group="{HAND_GROUP}" contype="0" conaffinity="0"/>
    </body>
    {bones}{still}
  </worldbody>
</mujoco>
"""
