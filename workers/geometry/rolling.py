"""The turn of an object that rolls on the support plane, from how far it travels: the rolling cue.

A ball, or a can lying on its side, that rolls without slipping about an axis ``a`` in the plane turns by
``d . (a x n) / r``: ``n`` the plane's normal, ``d`` its centre's travel along the plane, ``r`` the height
of its centre above the plane (for a ball ``a`` is across the travel, ``n x d / |d|``, and the turn is
``|d| / r``). These are the turns neither other cue sees: the cloud of a ball or of a can's side is the
same at any turn about that axis (ICP is blind to it), a plain surface gives optical flow nothing to
follow, and the hand that pushes it does not turn with it. On the selection corpora every rolled clip
ended 54-84 degrees off with the learned fusion (docs/method.md, "Rolling").

A pair rolls when, in its first frame,
- there is a support plane (the point map's ``support_plane``), and the object rests on it: the cloud's
  top (95th percentile of its points' heights) is at most ``rest_ratio`` times its width across the view
  (a ball's or a lying can's height is its diameter; a held object is lifted above it);
- its centre moves along the plane rather than off it (``along_plane``);
- the cloud's shape does not show a turn about an axis in the plane: the turn information about it
  (``workers.compose.evidence.smooth_turn_information``, averaged over ``information_window`` frames each
  way) is at most ``10 ** blind_information``. It is read from the object's body (``body_points``): a mask that
  lets in a strip of the table or a fingertip above the object gives a lying can a shape that shows its
  roll. About every such axis (a ball), the object rolls across its travel;
  about one only (a can on its side: at most ``10 ** one_axis_information`` about it, within
  ``axis_cone_deg`` of the axis across the travel), about that one, by the part of its travel across it.
Centres are smoothed over ``centroid_window`` frames (the mask's boundary noise would otherwise read as
turns); ``r`` is half the median top over ``radius_window`` frames each way. With the camera's motion
(the point map's poses) the travel is measured in the world, and the turn includes the camera's.

``with_rolled_turns`` replaces a rotation's turn about the rolling axis by the rolling cue's and keeps its
turn about the other axes: that is what the cues still see (a ball's spin about the plane's normal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.spatial.transform import Rotation

MIN_POINTS = 30  # a cloud (or its body) with fewer points is not judged


class RollingParams(BaseModel):
    """When an object is taken to roll on the support plane (``compose.rolling``; docs/method.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(True, description="set the turn of an object rolling on the support plane by its travel")
    rest_ratio: float = Field(
        1.5, gt=0, description="resting: the cloud's top above the plane is at most this times its width"
    )
    along_plane: float = Field(
        0.5, ge=0, description="rolling: the centre's travel off the plane is at most this share of its travel along it"
    )
    blind_information: float = Field(
        -1.2, description="log10 turn information about the rolling axis at or below which the shape does not show it"
    )
    one_axis_information: float = Field(
        -1.5, description="log10 turn information at or below which the shape hides a turn about that axis alone"
    )
    axis_cone_deg: float = Field(
        45.0, ge=0, le=90, description="that axis is the rolling axis within this angle of the one across the travel"
    )
    information_window: int = Field(3, ge=0, description="frames each way the turn information is averaged over")
    centroid_window: int = Field(5, ge=1, description="frames in the centred window that smooths the centres")
    radius_window: int = Field(5, ge=0, description="frames each way over which the rolling radius is the median")
    floor_m: float = Field(
        0.005, ge=0, description="the shape test leaves out points this close to the plane (the mask's leaks onto it)"
    )
    ceiling_ratio: float = Field(
        1.1, ge=0, description="and points above this times the cloud's top (leaks onto a finger or beyond); 0: keep"
    )


@dataclass(frozen=True)
class Rolls:
    """The rolling cue of each frame pair."""

    rolling: np.ndarray  # (P,) bool: the object rolls on the plane over the pair
    axes: np.ndarray  # (P, 3) the rolling axis, frame i's camera axes (zeros where not rolling)
    rotations: np.ndarray  # (P, 3, 3) the rolling turn as a camera-frame rotation i -> j (identity where not)

    @classmethod
    def none(cls, count: int) -> Rolls:
        return cls(np.zeros(count, bool), np.zeros((count, 3)), np.tile(np.eye(3), (count, 1, 1)))


def _smoothed(centroid: np.ndarray, window: int) -> np.ndarray:
    """Centres averaged over a centred window of finite neighbours (NaN stays NaN)."""
    out = np.array(centroid, dtype=np.float64, copy=True)
    half = window // 2
    finite = np.isfinite(centroid).all(axis=1)
    for k in np.flatnonzero(finite):
        near = slice(max(0, k - half), k + half + 1)
        out[k] = centroid[near][finite[near]].mean(axis=0)
    return out


def _top_and_width(cloud: np.ndarray, plane: np.ndarray) -> tuple[float, float]:
    """The cloud's top above the plane (95th percentile of heights) and its half-width across the view
    (3rd to 97th percentile along the horizontal direction perpendicular to the line of sight)."""
    normal, offset = plane[:3], plane[3]
    top = float(np.percentile(cloud @ normal - offset, 95))
    centre = cloud.mean(axis=0)
    view = centre - (centre @ normal) * normal
    side = np.cross(normal, view / max(float(np.linalg.norm(view)), 1e-12))
    across = cloud @ side
    return top, float(np.percentile(across, 97) - np.percentile(across, 3)) / 2.0


def tops_and_widths(
    points: list[np.ndarray], support_plane: np.ndarray, min_points: int = MIN_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """(T,) each frame's cloud top above the support plane and its half-width across the view (NaN without
    a plane or with fewer than ``min_points`` points)."""
    frames = len(points)
    top = np.full(frames, np.nan)
    width = np.full(frames, np.nan)
    for k in range(frames):
        if len(points[k]) >= min_points and np.isfinite(support_plane[k]).all():
            top[k], width[k] = _top_and_width(np.asarray(points[k], np.float64), support_plane[k])
    return top, width


def resting(top, width, params: RollingParams):
    """Whether a cloud with this top above the plane and half-width across the view rests on the plane (a
    ball's or a lying can's height is its diameter; False where either is NaN)."""
    return top <= params.rest_ratio * 2.0 * width


def body_points(cloud: np.ndarray, plane: np.ndarray, top: float, params: RollingParams) -> np.ndarray:
    """The points of a resting cloud that the shape test reads: higher than ``floor_m`` above the plane and
    (``ceiling_ratio`` > 0) lower than ``ceiling_ratio`` times the cloud's ``top`` above it."""
    height = cloud @ plane[:3] - plane[3]
    keep = height > params.floor_m
    if params.ceiling_ratio > 0:
        keep &= height < params.ceiling_ratio * top
    return cloud[keep]


def frames_needing_information(
    points: list[np.ndarray],
    support_plane: np.ndarray,
    params: RollingParams = RollingParams(),
    min_points: int = MIN_POINTS,
    tops: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(T,) bool: the frames whose turn information ``rolling_turns`` reads, those within
    ``information_window`` of a frame resting on the plane (computing it elsewhere changes nothing);
    ``tops``: ``tops_and_widths``' result when already computed."""
    if not params.enabled:
        return np.zeros(len(points), bool)
    top, width = tops if tops is not None else tops_and_widths(points, support_plane, min_points)
    needed = np.zeros(len(points), bool)
    for k in np.flatnonzero(resting(top, width, params)):
        needed[max(0, k - params.information_window) : k + params.information_window + 1] = True
    return needed


def rolling_axis(
    information: np.ndarray, normal: np.ndarray, along: np.ndarray, params: RollingParams
) -> np.ndarray | None:
    """The axis in the plane the object rolls about, or None where its shape shows the turn (a box slides).

    Where the shape shows no turn about any axis in the plane (a ball): the axis across the travel. Where
    it shows clearly none about one of them (a can on its side: its own axis, the turn information at most
    ``10 ** one_axis_information``) within ``axis_cone_deg`` of that: that axis, which is steadier than the
    travel's direction (the mask's noise moves the centre). Else the axis across the travel where the shape
    does not show a turn about it."""
    across = np.cross(normal, along)
    across /= np.linalg.norm(across)
    basis = np.stack([across, np.cross(normal, across)])  # (2, 3): across the travel, along it
    values, vectors = np.linalg.eigh(basis @ information @ basis.T)
    shown = np.log10(np.maximum(values, 1e-12))
    if shown[1] <= params.blind_information:
        return across
    if shown[0] <= params.one_axis_information and abs(vectors[0, 0]) >= np.cos(np.radians(params.axis_cone_deg)):
        axis = vectors[:, 0] @ basis
        return axis if axis @ across >= 0 else -axis
    if np.log10(max(float(across @ information @ across), 1e-12)) <= params.blind_information:
        return across
    return None


def rolling_turns(
    points: list[np.ndarray],
    centroid: np.ndarray,
    support_plane: np.ndarray,
    turn_information: np.ndarray,
    camera_rotations: np.ndarray,
    camera_translations: np.ndarray,
    pairs: list[tuple[int, int]],
    params: RollingParams = RollingParams(),
    min_points: int = MIN_POINTS,
    tops: tuple[np.ndarray, np.ndarray] | None = None,
) -> Rolls:
    """The rolling cue for ``pairs`` (i, j) of a video.

    ``points`` per frame (N, 3) and ``centroid`` (T, 3) in the camera frame; ``support_plane`` (T, 4) (NaN
    where none); ``turn_information`` (T, 3, 3) the shape's turn information matrix per frame (NaN where
    not computed); ``camera_rotations`` (T, 3, 3) and ``camera_translations`` (T, 3): ``T_cam0_cam`` (the
    identity for a still camera); ``tops``: ``tops_and_widths``' result when already computed.
    """
    count = len(pairs)
    if not params.enabled or not count:
        return Rolls.none(count)
    centres = _smoothed(np.asarray(centroid, np.float64), params.centroid_window)
    top, width = tops if tops is not None else tops_and_widths(points, support_plane, min_points)
    informed = np.isfinite(turn_information).all(axis=(1, 2))
    rolling = np.zeros(count, bool)
    axes = np.zeros((count, 3))
    rotations = np.tile(np.eye(3), (count, 1, 1))
    for p, (i, j) in enumerate(pairs):
        if not (np.isfinite(top[i]) and np.isfinite(centres[i]).all() and np.isfinite(centres[j]).all()):
            continue
        if not resting(top[i], width[i], params):
            continue
        normal = support_plane[i, :3]
        r_i, r_j = camera_rotations[i], camera_rotations[j]
        travel = r_i.T @ (r_j @ centres[j] + camera_translations[j] - camera_translations[i]) - centres[i]
        along = travel - (travel @ normal) * normal
        distance = float(np.linalg.norm(along))
        if distance < 1e-12 or abs(float(travel @ normal)) > params.along_plane * distance:
            continue
        near = slice(max(0, i - params.information_window), i + params.information_window + 1)
        if not informed[near].any():
            continue
        axis = rolling_axis(turn_information[near][informed[near]].mean(axis=0), normal, along, params)
        if axis is None:
            continue
        radius = float(np.nanmedian(top[max(0, i - params.radius_window) : i + params.radius_window + 1])) / 2.0
        if radius <= 0:
            continue
        angle = float(along @ np.cross(axis, normal)) / radius  # rolling without slipping: v = r w x n
        rolling[p], axes[p] = True, axis
        rotations[p] = r_j.T @ r_i @ Rotation.from_rotvec(angle * axis).as_matrix()
    return Rolls(rolling, axes, rotations)


def with_rolled_turns(rotations: np.ndarray, rolls: Rolls) -> np.ndarray:
    """(P, 3, 3) ``rotations`` with their turn about each rolling pair's axis replaced by the rolling cue's
    (the component of the rotation vector along the axis), the rest kept; unchanged where not rolling."""
    out = np.array(rotations, dtype=np.float64, copy=True)
    rows = np.flatnonzero(rolls.rolling)
    if not len(rows):
        return out
    axis = rolls.axes[rows]
    turn = Rotation.from_matrix(out[rows]).as_rotvec()
    rolled = Rotation.from_matrix(rolls.rotations[rows]).as_rotvec()
    along = np.einsum("pi,pi->p", turn, axis) - np.einsum("pi,pi->p", rolled, axis)
    out[rows] = Rotation.from_rotvec(turn - along[:, None] * axis).as_matrix()
    return out
