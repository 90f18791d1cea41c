"""The mathematical pieces of ComPose: rotations and SLERP, weighted Procrustes, ICP, smoothing, Umeyama.

Conventions: quaternions are scalar-last ``xyzw``; rotation matrices act on column vectors
(``q = R @ p``); arrays carry their shape in the docstrings (``(N, 3)`` points, ``(B, 21, 3)`` joints).
"""
