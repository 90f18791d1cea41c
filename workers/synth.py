"""A procedural corpus generator: short H.264 clips of a textured object moved by a hand-coloured blob.

This is the corpus the project makes for itself (the README's demo, tests, benchmarks): each clip
has a textured table, a textured box that translates and rotates, and a skin-coloured hand shape
that approaches, holds and carries it. The camera intrinsics it was "shot" with go into the
manifest. Same spec, same bytes: all randomness comes from the seed and x264 runs single-threaded.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass

import numpy as np

from workers.video_io import encode_mp4

PROMPTS = ("pick up the box", "move the box to the left", "rotate the box", "lift the box")


@dataclass(frozen=True)
class SynthSpec:
    videos: int = 3
    seed: int = 0
    frames: int = 48
    width: int = 320
    height: int = 240
    fps: float = 24.0

    def __post_init__(self):
        if self.width % 2 or self.height % 2 or self.width < 16 or self.height < 16:
            raise ValueError(f"frame size must be even and at least 16x16, got {self.width}x{self.height}")


def _texture(rng: np.random.Generator, h: int, w: int, cells: int) -> np.ndarray:
    """A random colour checkerboard (h, w, 3) uint8."""
    colours = rng.integers(40, 230, size=(2, 3))
    yy, xx = np.mgrid[0:h, 0:w]
    board = ((yy * cells // h + xx * cells // w) % 2).astype(np.int64)
    return colours[board].astype(np.uint8)


def render_clip(spec: SynthSpec, index: int) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Frames (F, H, W, 3) uint8 of clip ``index`` and the intrinsics (fx, fy, cx, cy) in pixels."""
    import cv2

    rng = np.random.default_rng([spec.seed, index])
    h, w = spec.height, spec.width
    background = _texture(rng, h, w, cells=int(rng.integers(6, 12)))
    background = cv2.GaussianBlur(background, (0, 0), 1.0)
    side = int(min(h, w) * rng.uniform(0.22, 0.32))
    box = _texture(rng, side, side, cells=4)
    start = np.array([rng.uniform(0.25, 0.45) * w, rng.uniform(0.45, 0.65) * h])
    travel = np.array([rng.uniform(0.2, 0.35) * w, -rng.uniform(0.1, 0.25) * h])
    spin_deg = rng.uniform(30.0, 120.0) * rng.choice([-1.0, 1.0])
    skin = np.array([rng.integers(150, 230), rng.integers(110, 170), rng.integers(90, 140)], dtype=np.float64)
    frames = np.empty((spec.frames, h, w, 3), np.uint8)
    for t in range(spec.frames):
        phase = t / max(1, spec.frames - 1)
        carry = float(np.clip((phase - 0.3) / 0.5, 0.0, 1.0))
        centre = start + travel * (0.5 - 0.5 * math.cos(math.pi * carry))
        angle = spin_deg * carry
        frame = background.copy()
        rotation = cv2.getRotationMatrix2D((side / 2, side / 2), angle, 1.0)
        rotation[:, 2] += centre - side / 2
        warped = cv2.warpAffine(box, rotation, (w, h), flags=cv2.INTER_LINEAR)
        mask = cv2.warpAffine(np.full((side, side), 255, np.uint8), rotation, (w, h)) > 127
        frame[mask] = warped[mask]
        approach = float(np.clip(phase / 0.3, 0.0, 1.0))
        hand = centre + np.array([side * 0.6, -side * 0.6]) + (1 - approach) * np.array([0.3 * w, -0.3 * h])
        axes = (int(side * 0.45), int(side * 0.3))
        cv2.ellipse(frame, (int(hand[0]), int(hand[1])), axes, 35.0 + angle, 0, 360, skin.tolist(), -1, cv2.LINE_AA)
        frames[t] = frame
    focal = (w / 2) / math.tan(math.radians(rng.uniform(55.0, 75.0)) / 2)
    return frames, (focal, focal, (w - 1) / 2, (h - 1) / 2)


def _replace_if_changed(tmp_path: str, path: str) -> None:
    """Move ``tmp_path`` to ``path`` unless ``path`` already holds the same bytes.

    Regenerating an unchanged corpus then leaves file times alone, so a pipeline run over it
    stays fully cached.
    """
    if os.path.exists(path):
        with open(tmp_path, "rb") as new, open(path, "rb") as old:
            if new.read() == old.read():
                os.remove(tmp_path)
                return
    os.replace(tmp_path, path)


def write_corpus(out_dir: str, spec: SynthSpec) -> str:
    """Render and encode ``spec.videos`` clips into ``out_dir`` and write ``manifest.csv``; returns its path."""
    os.makedirs(out_dir, exist_ok=True)
    rows = []
    for index in range(spec.videos):
        video_id = f"synth_{spec.seed:03d}_{index:03d}"
        frames, (fx, fy, cx, cy) = render_clip(spec, index)
        path = os.path.join(out_dir, f"{video_id}.mp4")
        encode_mp4(path + ".tmp.mp4", frames, spec.fps)
        _replace_if_changed(path + ".tmp.mp4", path)
        rows.append({"uri": f"{video_id}.mp4", "video_id": video_id, "prompt": PROMPTS[index % len(PROMPTS)],
                     "fps": spec.fps, "fx": round(fx, 4), "fy": round(fy, 4), "cx": cx, "cy": cy})
    manifest = os.path.join(out_dir, "manifest.csv")
    with open(manifest + ".tmp", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    _replace_if_changed(manifest + ".tmp", manifest)
    return manifest
