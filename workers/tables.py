"""Arrow schemas shared by stages, backends, loaders and the evaluation, with numpy converters.

``TRAJECTORY_SCHEMA`` (per frame): an object trajectory ``T_cam_obj``.
    ``frame_index`` (the decoded frame), ``source_frame_index`` (the frame's ordinal in the source
    video, which ground truth is indexed by), ``timestamp_s``, ``quat_xyzw``, ``t_xyz_m`` (metres,
    OpenCV camera frame), ``valid``.

``PAIRS_SCHEMA`` (per consecutive frame pair i -> j): the two rotation cues and their fusion.
    ``q_obj_xyzw`` (ICP), ``q_hand_xyzw`` (weighted Procrustes), ``alpha`` (weight of the hand cue),
    ``q_fused_xyzw``, ``obj_valid`` (False when ICP had too few points), ``joint_weights`` (21).
    Relative rotations act in the camera frame: ``R_j = R_ij @ R_i``.

Ground-truth tables of a corpus (``gt/<video_id>/``), indexed by ``frame_index`` = source frame ordinal:
``GT_POSE_SCHEMA`` object pose, ``GT_HAND_SCHEMA`` the 21 joints (MediaPipe / OpenPose order) in
camera metres and pixels, ``GT_DEPTH_SCHEMA`` 16-bit PNG depth with its metric scale, and
``GT_MASK_SCHEMA`` 8-bit PNG labels (0 background, 1 object, 2 hand).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

NUM_JOINTS = 21
HAND_BONES = (
    [(0, 1), (1, 2), (2, 3), (3, 4)]
    + [(0, 5), (0, 9), (0, 13), (0, 17)]
    + [(b + i, b + i + 1) for b in (5, 9, 13, 17) for i in range(3)]
)
"""The 20 bones of the 21-joint hand: thumb chain, wrist to each knuckle, the finger phalanges."""
KNUCKLE_LINE = [(5, 9), (9, 13), (13, 17)]
"""Links across the knuckles, which close the palm in drawings."""
FINGERTIPS = (4, 8, 12, 16, 20)
KNUCKLES = (5, 9, 13, 17)
QUAT = pa.list_(pa.float64(), 4)
VEC3 = pa.list_(pa.float64(), 3)
JOINTS_3D = pa.list_(pa.list_(pa.float64(), 3), NUM_JOINTS)
JOINTS_2D = pa.list_(pa.list_(pa.float64(), 2), NUM_JOINTS)

TRAJECTORY_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("source_frame_index", pa.int32()),
        ("timestamp_s", pa.float64()),
        ("quat_xyzw", QUAT),
        ("t_xyz_m", VEC3),
        ("valid", pa.bool_()),
    ]
)

PAIRS_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("next_frame_index", pa.int32()),
        ("q_obj_xyzw", QUAT),
        ("q_hand_xyzw", QUAT),
        ("alpha", pa.float64()),
        ("q_fused_xyzw", QUAT),
        ("obj_valid", pa.bool_()),
        ("joint_weights", pa.list_(pa.float64(), NUM_JOINTS)),
    ]
)

GT_POSE_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("timestamp_s", pa.float64()),
        ("quat_xyzw", QUAT),
        ("t_xyz_m", VEC3),
        ("valid", pa.bool_()),
    ]
)

GT_HAND_SCHEMA = pa.schema(
    [
        ("frame_index", pa.int32()),
        ("joints_cam_m", JOINTS_3D),
        ("joints_px", JOINTS_2D),
        ("valid", pa.bool_()),
        ("handedness", pa.string()),
    ]
)

GT_DEPTH_SCHEMA = pa.schema([("frame_index", pa.int32()), ("depth_png", pa.binary()), ("depth_scale_m", pa.float64())])
GT_MASK_SCHEMA = pa.schema([("frame_index", pa.int32()), ("mask_png", pa.binary())])


def column_array(table: pa.Table, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A fixed-size-list column as a float64 array of shape (rows, *shape)."""
    values = table.column(name).combine_chunks()
    while pa.types.is_fixed_size_list(values.type):
        values = values.flatten()
    return np.asarray(values.to_numpy(zero_copy_only=False), dtype=np.float64).reshape(len(table), *shape)


def fixed_list(values: np.ndarray, type_: pa.DataType) -> pa.Array:
    """Build a (nested) fixed-size-list Arrow array from a float array of matching trailing shape."""
    flat = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    array: pa.Array = pa.array(flat, type=pa.float64())
    sizes = []
    t = type_
    while pa.types.is_fixed_size_list(t):
        sizes.append(t.list_size)
        t = t.value_type
    for size in reversed(sizes):
        array = pa.FixedSizeListArray.from_arrays(array, size)
    return array.cast(type_)


def trajectory_table(frame_index, source_frame_index, timestamp_s, quat_xyzw, t_xyz_m, valid) -> pa.Table:
    return pa.Table.from_arrays(
        [
            pa.array(np.asarray(frame_index, dtype=np.int32)),
            pa.array(np.asarray(source_frame_index, dtype=np.int32)),
            pa.array(np.asarray(timestamp_s, dtype=np.float64)),
            fixed_list(quat_xyzw, QUAT),
            fixed_list(t_xyz_m, VEC3),
            pa.array(np.asarray(valid, dtype=bool)),
        ],
        schema=TRAJECTORY_SCHEMA,
    )
