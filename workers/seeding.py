"""Per-video random generators: the same seed, video and purpose always give the same draws."""

from __future__ import annotations

import zlib

import numpy as np


def video_rng(seed: int, video_id: str, salt: str) -> np.random.Generator:
    """A generator that depends only on the seed, the video and ``salt`` (the backend or purpose)."""
    return np.random.default_rng([seed, zlib.crc32(video_id.encode()), zlib.crc32(salt.encode())])
