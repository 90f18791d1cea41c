"""The synthetic objects: each a rigid set of MuJoCo primitives in its own frame, plus its mesh.

The object frame's origin is the object's centre; +z is its up axis when it stands on the table.
``SHAPES`` spans the cases the ComPose paper finds hard: a box, a can, a bottle, a mug with a
handle, a drill-like composite, a plain sphere (rotationally symmetric: its rotation is invisible
to geometry) and a textureless box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Part:
    kind: str  # "box" (size = half extents), "cylinder" (radius, half height), "sphere" (radius,)
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Shape:
    name: str
    prompt: str
    parts: tuple[Part, ...]
    textured: bool = True


SHAPES: dict[str, Shape] = {
    s.name: s
    for s in (
        Shape("box", "pick up the box", (Part("box", (0.030, 0.045, 0.065)),)),
        Shape("can", "pick up the can", (Part("cylinder", (0.033, 0.060)),)),
        Shape(
            "bottle",
            "pick up the bottle",
            (
                Part("cylinder", (0.032, 0.055), (0, 0, -0.025)),
                Part("cylinder", (0.014, 0.025), (0, 0, 0.055)),
                Part("cylinder", (0.017, 0.008), (0, 0, 0.085)),
            ),
        ),
        Shape(
            "mug",
            "pick up the mug",
            (
                Part("cylinder", (0.038, 0.045)),
                Part("box", (0.007, 0.008, 0.030), (0.058, 0, 0)),
                Part("box", (0.012, 0.008, 0.006), (0.046, 0, 0.026)),
                Part("box", (0.012, 0.008, 0.006), (0.046, 0, -0.026)),
            ),
        ),
        Shape(
            "drill",
            "pick up the drill",
            (
                Part("box", (0.025, 0.070, 0.035), (0, 0.01, 0.035)),
                Part("cylinder", (0.012, 0.030), (0, -0.085, 0.045), (90, 0, 0)),
                Part("box", (0.018, 0.022, 0.050), (0, 0.045, -0.045), (15, 0, 0)),
            ),
        ),
        Shape("sphere", "pick up the ball", (Part("sphere", (0.040,)),), textured=False),
        Shape("plain_box", "pick up the grey box", (Part("box", (0.035, 0.035, 0.050)),), textured=False),
    )
}


def part_matrix(part: Part) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_euler("xyz", part.euler_deg, degrees=True).as_matrix()
    transform[:3, 3] = part.pos
    return transform


def shape_mesh(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices and (F, 3) triangles of the object in its frame, metres."""
    import open3d as o3d

    merged = o3d.geometry.TriangleMesh()
    for part in shape.parts:
        if part.kind == "box":
            hx, hy, hz = part.size
            mesh = o3d.geometry.TriangleMesh.create_box(2 * hx, 2 * hy, 2 * hz)
            mesh.translate((-hx, -hy, -hz))
        elif part.kind == "cylinder":
            mesh = o3d.geometry.TriangleMesh.create_cylinder(part.size[0], 2 * part.size[1], resolution=32)
        else:
            mesh = o3d.geometry.TriangleMesh.create_sphere(part.size[0], resolution=16)
        mesh.transform(part_matrix(part))
        merged += mesh
    return np.asarray(merged.vertices).copy(), np.asarray(merged.triangles).copy()


def bottom_offset(shape: Shape) -> float:
    """Height of the object's centre above the table when it stands upright."""
    vertices, _ = shape_mesh(shape)
    return float(-vertices[:, 2].min())


FAMILIES = ("box", "can", "bottle", "ball", "mug", "block")
"""The procedural families of ``random_shape`` (the ``diverse`` corpus): each with random proportions."""


def random_shape(rng: np.random.Generator, families: tuple[str, ...] = FAMILIES) -> Shape:
    """A procedurally varied object of one of ``families``: random sizes and aspect ratios, textured or plain."""
    family = families[int(rng.integers(len(families)))]
    u = rng.uniform
    if family == "box":
        parts = (Part("box", tuple(float(v) for v in u(0.018, 0.07, 3))),)
    elif family == "can":
        parts = (Part("cylinder", (float(u(0.022, 0.045)), float(u(0.025, 0.08)))),)
    elif family == "bottle":
        radius, half = float(u(0.024, 0.04)), float(u(0.04, 0.07))
        neck, neck_half = float(u(0.009, 0.018)), float(u(0.012, 0.03))
        parts = (
            Part("cylinder", (radius, half), (0, 0, -neck_half)),
            Part("cylinder", (neck, neck_half), (0, 0, half)),
            Part("cylinder", (neck * 1.2, 0.008), (0, 0, half + neck_half)),
        )
    elif family == "ball":
        parts = (Part("sphere", (float(u(0.028, 0.05)),)),)
    elif family == "mug":
        radius, half = float(u(0.03, 0.045)), float(u(0.032, 0.055))
        parts = (
            Part("cylinder", (radius, half)),
            Part("box", (0.007, 0.008, 0.6 * half), (radius + 0.02, 0, 0)),
            Part("box", (0.012, 0.008, 0.006), (radius + 0.008, 0, 0.55 * half)),
            Part("box", (0.012, 0.008, 0.006), (radius + 0.008, 0, -0.55 * half)),
        )
    else:
        parts = tuple(
            Part(
                "box",
                tuple(float(v) for v in u(0.012, 0.04, 3)),
                tuple(float(v) for v in u(-0.03, 0.03, 3)),
                tuple(float(v) for v in u(-40, 40, 3)),
            )
            for _ in range(int(rng.integers(2, 4)))
        )
    textured = bool(u() < 0.7)
    noun = family if textured else f"plain {family}"
    return Shape(noun.replace(" ", "_"), f"pick up the {noun}", parts, textured)
