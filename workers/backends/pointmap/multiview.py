"""pointmap ``vggt`` / ``pi3`` / ``flow3r``: multi-frame 3D foundation models (the paper's quality path
on GPUs), over long videos in overlapping chunks joined by Sim(3) alignment.

None of the three is on PyPI: the backend imports the package when the user has installed it from
its repository, and otherwise fails with the install hint. One forward pass does not fit a long
video (VGGT needs about 21 GB for 100 frames and degrades beyond about 100), so frames go through the
model in chunks of ``chunk`` frames overlapping by ``overlap``. Every chunk comes back in its own
world frame and scale (VGGT: the chunk's first camera; Pi3 / Flow3R: arbitrary). Each chunk is
mapped onto the video's frame by the similarity (scale, rotation, translation) that best aligns its
points with the previous chunks' points of the same pixels of the overlapping frames (Umeyama,
weighted by both predictions' confidence, on the most confident pixels), and the whole video is then
expressed in frame 0's camera. Frames seen twice keep the earlier chunk's prediction.

Model output formats handled (per chunk of S frames):
- VGGT: ``world_points`` (1, S, H, W, 3), ``world_points_conf`` (1, S, H, W) (>= 1), ``pose_enc``
  (1, S, 9) decoded by ``pose_encoding_to_extri_intri`` into camera-from-world 3 x 4 extrinsics;
- Pi3 and Flow3R: ``points`` (1, S, H, W, 3), ``conf`` (1, S, H, W, 1) logits, ``camera_poses``
  (1, S, 4, 4) camera-to-world (OpenCV).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field

from pipeline.corpus import VideoItem
from pipeline.stage import StageError
from workers.backends import BackendParams
from workers.devices import DeviceParams
from workers.geometry.alignment import umeyama
from workers.pretrained import weights_identity
from workers.tracks import Frames, HandTrack, MaskTrack, PointTrack

INSTALL = {
    "vggt": "install VGGT from its repository (github.com/facebookresearch/vggt: clone, then pip install -e .)",
    "pi3": "install Pi3 from its repository (github.com/yyfz/Pi3: clone, then pip install -e .)",
    "flow3r": "put Flow3R's repository (github.com/Kidrauh/flow3r) on PYTHONPATH; it has no package metadata",
}


@dataclass
class ChunkGeometry:
    """Dense geometry of consecutive frames in one world frame."""

    points: np.ndarray  # (F, H, W, 3)
    confidence: np.ndarray  # (F, H, W), larger is more confident
    cam_to_world: np.ndarray  # (F, 4, 4)


def chunk_ranges(frames: int, chunk: int, overlap: int) -> list[tuple[int, int]]:
    """[start, end) ranges of ``chunk`` frames, consecutive ones sharing ``overlap`` frames."""
    if overlap >= chunk:
        raise ValueError(f"overlap ({overlap}) must be smaller than chunk ({chunk})")
    if frames <= chunk:
        return [(0, frames)]
    ranges, start = [], 0
    while True:
        end = min(start + chunk, frames)
        ranges.append((start, end))
        if end == frames:
            return ranges
        start = end - overlap


def from_extrinsics(world_points: np.ndarray, confidence: np.ndarray, extrinsic: np.ndarray) -> ChunkGeometry:
    """Geometry from (S, H, W, 3) points, (S, H, W) confidence and (S, 3, 4) camera-from-world extrinsics."""
    world_from_cam = np.tile(np.eye(4), (len(extrinsic), 1, 1))
    for k, e in enumerate(np.asarray(extrinsic, dtype=np.float64)):
        world_from_cam[k, :3, :3] = e[:, :3].T
        world_from_cam[k, :3, 3] = -e[:, :3].T @ e[:, 3]
    return ChunkGeometry(np.asarray(world_points, np.float32), np.asarray(confidence, np.float32), world_from_cam)


def from_vggt(outputs: dict, image_size: tuple[int, int]) -> ChunkGeometry:
    from vggt.utils.pose_enc import pose_encoding_to_extri_intri

    extrinsic, _ = pose_encoding_to_extri_intri(outputs["pose_enc"], image_size)
    return from_extrinsics(
        outputs["world_points"][0].detach().float().cpu().numpy(),
        outputs["world_points_conf"][0].detach().float().cpu().numpy(),
        extrinsic[0].detach().cpu().numpy(),
    )


def from_pi3(outputs: dict) -> ChunkGeometry:
    """Pi3 and Flow3R share this output format."""
    conf = outputs["conf"][0].detach().float().cpu().numpy()
    conf = 1.0 / (1.0 + np.exp(-conf[..., 0] if conf.ndim == 4 else -conf))
    return ChunkGeometry(
        outputs["points"][0].detach().float().cpu().numpy(),
        conf,
        outputs["camera_poses"][0].detach().float().cpu().numpy().astype(np.float64),
    )


def transform_geometry(
    geometry: ChunkGeometry, scale: float, rotation: np.ndarray, translation: np.ndarray
) -> ChunkGeometry:
    """Apply x -> s R x + t to the points and to the camera positions (orientations rotate by R)."""
    points = scale * geometry.points.astype(np.float64) @ rotation.T + translation
    poses = geometry.cam_to_world.copy()
    poses[:, :3, :3] = rotation @ poses[:, :3, :3]
    poses[:, :3, 3] = scale * poses[:, :3, 3] @ rotation.T + translation
    return ChunkGeometry(points.astype(np.float32), geometry.confidence, poses)


def join_chunks(
    ranges: list[tuple[int, int]], chunks: list[ChunkGeometry], keep_fraction: float = 0.5
) -> ChunkGeometry:
    """The whole video's geometry in frame 0's camera, from chunks predicted over ``ranges``."""
    first = np.linalg.inv(chunks[0].cam_to_world[0])
    joined = transform_geometry(chunks[0], 1.0, first[:3, :3], first[:3, 3])
    points, conf, poses = [joined.points], [joined.confidence], [joined.cam_to_world]
    covered = ranges[0][1]
    for (start, end), chunk in zip(ranges[1:], chunks[1:]):
        shared = covered - start
        if shared < 1:
            raise ValueError(f"chunk [{start}, {end}) does not overlap the frames before it")
        previous_points = np.concatenate(points)[start:covered].reshape(-1, 3).astype(np.float64)
        previous_conf = np.concatenate(conf)[start:covered].reshape(-1)
        these = chunk.points[:shared].reshape(-1, 3).astype(np.float64)
        weight = np.minimum(previous_conf, chunk.confidence[:shared].reshape(-1))
        usable = np.isfinite(previous_points).all(axis=1) & np.isfinite(these).all(axis=1)
        threshold = np.quantile(weight[usable], 1.0 - keep_fraction) if usable.any() else np.inf
        chosen = usable & (weight >= threshold)
        if chosen.sum() < 3:
            raise ValueError(f"chunk [{start}, {end}): fewer than 3 confident points shared with the previous frames")
        aligned = transform_geometry(chunk, *umeyama(these[chosen], previous_points[chosen], weights=weight[chosen]))
        points.append(aligned.points[shared:])
        conf.append(aligned.confidence[shared:])
        poses.append(aligned.cam_to_world[shared:])
        covered = end
    return ChunkGeometry(np.concatenate(points), np.concatenate(conf), np.concatenate(poses))


class Params(DeviceParams, BackendParams):
    name: Literal["vggt", "pi3", "flow3r"]
    checkpoint: str = Field(
        description="weights: a local file (.pt / .bin / .safetensors) or, for vggt and pi3, a hub id"
    )
    chunk: int = Field(60, ge=2, description="frames per forward pass")
    overlap: int = Field(10, ge=1, description="frames shared by consecutive chunks (their Sim(3) join)")
    long_side: int = Field(518, ge=14, description="model input long side in pixels (rounded to a multiple of 14)")

    def identity(self) -> dict:
        return {"checkpoint": weights_identity(self.checkpoint)}


class Backend:
    def __init__(self, params: Params):
        import importlib

        from workers.devices import torch_device

        self.params = params
        self.device = torch_device(params.device)
        module = {"vggt": "vggt.models.vggt", "pi3": "pi3.models.pi3", "flow3r": "flow3r.models.flow3r"}[params.name]
        try:
            cls = getattr(
                importlib.import_module(module), {"vggt": "VGGT", "pi3": "Pi3", "flow3r": "Flow3r"}[params.name]
            )
        except ImportError as exc:
            raise StageError(
                "missing_package",
                f"stages.pointmap.backend {params.name!r} needs its package, which is not "
                f"installed ({exc}): {INSTALL[params.name]}",
            ) from exc
        self.model = self._load(cls, params.checkpoint).to(self.device).eval()

    def _load(self, cls, checkpoint: str):
        import os

        import torch

        key = "stages.pointmap.backend.checkpoint"
        if os.path.isfile(checkpoint):
            if checkpoint.endswith(".safetensors"):
                from safetensors.torch import load_file

                state = load_file(checkpoint)
            else:
                state = torch.load(checkpoint, map_location="cpu", weights_only=True)
            model = cls()
            model.load_state_dict(state)
            return model
        if hasattr(cls, "from_pretrained"):
            try:
                return cls.from_pretrained(checkpoint)
            except Exception as exc:
                raise StageError("no_checkpoint", f"{key}: cannot load {checkpoint!r} ({exc})") from exc
        raise StageError(
            "no_checkpoint", f"{key}: {checkpoint!r} is not a file; {self.params.name} loads only local weights"
        )

    def predict(self, images) -> ChunkGeometry:
        import torch

        with torch.no_grad():
            if self.params.name == "vggt":
                return from_vggt(self.model(images.to(self.device)), tuple(images.shape[-2:]))
            return from_pi3(self.model(images[None].to(self.device)))

    def reconstruct(self, video: VideoItem, frames: Frames, masks: MaskTrack, hands: HandTrack) -> PointTrack:
        import cv2
        import torch

        from workers.geometry.rotations import matrix_to_quat

        p = self.params
        images = frames.images
        scale = p.long_side / max(frames.width, frames.height)
        width, height = (max(14, int(round(v * scale / 14)) * 14) for v in (frames.width, frames.height))
        batch = torch.from_numpy(
            np.stack([cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA) for img in images])
        )
        batch = batch.permute(0, 3, 1, 2).float() / 255.0
        ranges = chunk_ranges(len(images), p.chunk, p.overlap)
        geometry = join_chunks(ranges, [self.predict(batch[a:b]) for a, b in ranges])
        world_from_cam0 = np.linalg.inv(geometry.cam_to_world[0])
        points, confidence = [], []
        for k, mask in enumerate(masks.masks):
            if mask is None:
                points.append(np.zeros((0, 3)))
                confidence.append(0.0)
                continue
            small = cv2.resize(mask.astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST) > 0
            cam_from_world = np.linalg.inv(geometry.cam_to_world[k])
            world = geometry.points[k][small].astype(np.float64)
            points.append(world @ cam_from_world[:3, :3].T + cam_from_world[:3, 3])
            confidence.append(float(np.mean(geometry.confidence[k][small])) if small.any() else 0.0)
        cam0_from_cam = world_from_cam0 @ geometry.cam_to_world
        return PointTrack.from_clouds(
            points,
            confidence,
            matrix_to_quat(cam0_from_cam[:, :3, :3]),
            cam0_from_cam[:, :3, 3],
            np.ones(len(points), bool),
        )
