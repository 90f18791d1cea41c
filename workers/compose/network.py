"""The complementary pose estimation module (the paper's appendix table "Detailed network structure").

Per window of N frames: image patch tokens (DINOv2 ViT-S/14 in the ``paper`` preset, a small
convolutional patch embedder in the ``cpu`` preset) fused with the object mask, a frame positional
encoding, then four FrameAttention / GlobalAttention pairs and a mean pool per frame. Joint tokens
from the 2D and 3D joints attend to their frame's image tokens and then to every joint of the window,
twice. Heads give, per frame pair (i, j), 21 joint weights (softmax with temperature ``tau`` over a
head on the pair-averaged joint tokens) and alpha (sigmoid over the concatenated frame pools), and
per frame a translation residual delta from the frame pool and a width-96 centroid encoding.

Choices where the paper is silent, and why:
- mask fusion: the fraction of object pixels under each patch, concatenated to the patch feature and
  projected back to D, so the tokens know what is object without losing the image feature;
- frame positional encoding: sinusoidal in the frame's offset from the window's first frame (not its
  slot), because training windows have variable gaps;
- joint tokens: an MLP of the crop-normalised 2D joint, the wrist-relative 3D joint (in decimetres,
  to be of order one) and a learned per-joint embedding;
- the centroid encoder sees the centroid's viewing ray (unit vector), which is scale-free, and delta is
  predicted in units of the cloud's spread sigma_i: point maps from monocular models are metric only up
  to a per-video scale, and the residual must scale with them;
- the last layer of each head starts at zero: uniform joint weights, alpha = 0.5 and delta = 0, i.e.
  training starts from the untrained-fusion baseline rather than from noise;
- DINOv2 is frozen (its features are the input the paper describes) and its weights are not saved in
  ComPose checkpoints; the checkpoint names the backbone (local path or hub id) instead.

One addition to the paper: the frame pool also encodes the frame's object-centred 3D scene, a
sample of the object's point cloud and the 21 hand joints, both centred on the object's centroid in
units of its spread and flagged object / hand, through a shared point MLP and a max pool
(PointNet-style), projected (from zero) and added to the image pool. The paper's heads see DINOv2
features, which carry an object's shape; the ``cpu`` preset's backbone, trained from scratch on a
hundred synthetic clips, learnt which clip it saw rather than shape from 64-pixel crops, whereas the
cloud shows symmetry (where ICP cannot see rotation) and the joints whether the hand holds the
object (where the hand cue says nothing about it), in a form that carries over to unseen clips.
"""

from __future__ import annotations

import math
from typing import Literal

import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

from workers.geometry.hand import NUM_JOINTS

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class ComPoseConfig(BaseModel):
    """Architecture hyper-parameters; the two presets differ only in backbone, crop size and width."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    preset: Literal["paper", "cpu"] = "cpu"
    backbone: Literal["dinov2", "conv"] = "conv"
    backbone_id: str | None = Field(
        None, description="DINOv2 weights: a local directory or a hub id (dinov2 backbone only)"
    )
    crop_size: int = 64
    patch_size: int = 8
    dim: int = 64
    heads: int = 4
    attention_pairs: int = 4
    joint_blocks: int = 2
    centroid_dim: int = 96
    cloud_points: int = 128
    mlp_ratio: float = 4.0
    tau: float = 1.0
    evidence_features: int = Field(
        0, ge=0, description="per-pair cue evidence the alpha head also sees (0: none, as in the paper)"
    )
    evidence_dim: int = 32

    @classmethod
    def preset_config(cls, preset: str, **overrides) -> ComPoseConfig:
        if preset == "paper":
            base = dict(
                preset="paper",
                backbone="dinov2",
                backbone_id="facebook/dinov2-small",
                crop_size=224,
                patch_size=14,
                dim=384,
                heads=6,
            )
        elif preset == "cpu":
            base = dict(preset="cpu", backbone="conv", crop_size=64, patch_size=8, dim=64, heads=4)
        else:
            raise ValueError(f"unknown ComPose preset {preset!r}; choose 'paper' or 'cpu'")
        return cls(**{**base, **overrides})

    @property
    def tokens_per_frame(self) -> int:
        return (self.crop_size // self.patch_size) ** 2


class ConvPatchEmbed(nn.Module):
    """The ``cpu`` preset's backbone: a two-layer convolutional stem to one token per patch."""

    def __init__(self, config: ComPoseConfig):
        super().__init__()
        stem = max(16, config.dim // 2)
        self.layers = nn.Sequential(
            nn.Conv2d(3, stem, kernel_size=3, stride=2, padding=1),
            nn.GELU(),
            nn.Conv2d(stem, config.dim, kernel_size=config.patch_size // 2, stride=config.patch_size // 2),
        )
        self.position = nn.Parameter(torch.zeros(1, config.tokens_per_frame, config.dim))
        nn.init.trunc_normal_(self.position, std=0.02)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.layers(images).flatten(2).transpose(1, 2) + self.position


class Dinov2Features(nn.Module):
    """The ``paper`` preset's backbone: frozen DINOv2 patch tokens through transformers' Dinov2Model."""

    def __init__(self, config: ComPoseConfig):
        super().__init__()
        from transformers import Dinov2Model

        from workers.pretrained import quiet_weights_loading

        if not config.backbone_id:
            raise ValueError(
                "the dinov2 backbone needs backbone_id: a local DINOv2 directory "
                "or a hub id such as facebook/dinov2-small"
            )
        try:
            with quiet_weights_loading():
                self.model = Dinov2Model.from_pretrained(config.backbone_id)
        except OSError as exc:
            raise FileNotFoundError(
                f"cannot load DINOv2 weights {config.backbone_id!r} ({exc}); set the ComPose backbone_id to a local "
                "directory saved with save_pretrained, or to a hub id on a machine that can reach the hub"
            ) from exc
        if self.model.config.hidden_size != config.dim or self.model.config.patch_size != config.patch_size:
            raise ValueError(
                f"DINOv2 {config.backbone_id!r} has width {self.model.config.hidden_size} and patch "
                f"{self.model.config.patch_size}; the ComPose config expects {config.dim} and {config.patch_size}"
            )
        self.model.requires_grad_(False)
        self.model.eval()

    def train(self, mode: bool = True):
        super().train(mode)
        self.model.eval()
        return self

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            hidden = self.model(pixel_values=images).last_hidden_state
        return hidden[:, 1:]


def sinusoid(offsets: torch.Tensor, dim: int) -> torch.Tensor:
    """(B, N) frame offsets -> (B, N, dim) sinusoidal encodings."""
    half = dim // 2
    freqs = torch.exp(-math.log(1000.0) * torch.arange(half, dtype=torch.float32, device=offsets.device) / half)
    angles = offsets.float()[..., None] * freqs
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


class Block(nn.Module):
    """Pre-norm transformer block: (cross-)attention then MLP."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float, cross: bool = False):
        super().__init__()
        self.norm_q = nn.LayerNorm(dim)
        self.norm_kv = nn.LayerNorm(dim) if cross else None
        self.attention = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm_mlp = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        q = self.norm_q(x)
        kv = q if self.norm_kv is None else self.norm_kv(context)
        x = x + self.attention(q, kv, kv, need_weights=False)[0]
        return x + self.mlp(self.norm_mlp(x))


def _mlp(inputs: int, hidden: int, outputs: int) -> nn.Sequential:
    head = nn.Sequential(nn.Linear(inputs, hidden), nn.GELU(), nn.Linear(hidden, outputs))
    nn.init.zeros_(head[-1].weight)
    nn.init.zeros_(head[-1].bias)
    return head


class ComPoseNet(nn.Module):
    def __init__(self, config: ComPoseConfig):
        super().__init__()
        self.config = config
        d = config.dim
        self.backbone = Dinov2Features(config) if config.backbone == "dinov2" else ConvPatchEmbed(config)
        self.mask_fusion = nn.Linear(d + 1, d)
        self.frame_attention = nn.ModuleList(
            Block(d, config.heads, config.mlp_ratio) for _ in range(config.attention_pairs)
        )
        self.global_attention = nn.ModuleList(
            Block(d, config.heads, config.mlp_ratio) for _ in range(config.attention_pairs)
        )
        self.joint_embedding = nn.Parameter(torch.zeros(1, 1, NUM_JOINTS, d))
        nn.init.trunc_normal_(self.joint_embedding, std=0.02)
        self.joint_input = nn.Sequential(nn.Linear(5, d), nn.GELU(), nn.Linear(d, d))
        self.joint_cross = nn.ModuleList(
            Block(d, config.heads, config.mlp_ratio, cross=True) for _ in range(config.joint_blocks)
        )
        self.joint_global = nn.ModuleList(Block(d, config.heads, config.mlp_ratio) for _ in range(config.joint_blocks))
        self.scene_encoder = nn.Sequential(nn.Linear(5, d), nn.GELU(), nn.Linear(d, d))
        self.scene_projection = nn.Linear(d, d)
        nn.init.zeros_(self.scene_projection.weight)
        nn.init.zeros_(self.scene_projection.bias)
        self.weight_head = _mlp(d, d, 1)
        self.evidence_encoder = (
            nn.Sequential(
                nn.Linear(config.evidence_features, config.evidence_dim),
                nn.GELU(),
                nn.Linear(config.evidence_dim, config.evidence_dim),
            )
            if config.evidence_features
            else None
        )
        self.alpha_head = _mlp(2 * d + (config.evidence_dim if config.evidence_features else 0), d, 1)
        self.centroid_encoder = nn.Sequential(
            nn.Linear(3, config.centroid_dim), nn.GELU(), nn.Linear(config.centroid_dim, config.centroid_dim)
        )
        self.translation_head = _mlp(d + config.centroid_dim, d, 3)
        self.register_buffer("pixel_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def trainable_state_dict(self) -> dict[str, torch.Tensor]:
        """The parameters a checkpoint holds: everything but a frozen pretrained backbone."""
        state = self.state_dict()
        if self.config.backbone == "dinov2":
            state = {k: v for k, v in state.items() if not k.startswith("backbone.")}
        return state

    @property
    def frozen_backbone(self) -> bool:
        """Whether the backbone is frozen (DINOv2): its per-frame features never change during training, so
        they can be computed once per frame and cached (``workers.compose.training.cache_frame_features``)."""
        return self.config.backbone == "dinov2"

    def backbone_features(self, images: torch.Tensor) -> torch.Tensor:
        """(F, tokens, D) the backbone's patch tokens for F frames' crops (F, S, S, 3) uint8."""
        c = self.config
        pixels = images.reshape(-1, c.crop_size, c.crop_size, 3).permute(0, 3, 1, 2).float() / 255.0
        return self.backbone((pixels - self.pixel_mean) / self.pixel_std)

    def encode_frames(
        self, images: torch.Tensor | None, masks: torch.Tensor, features: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(F, tokens, D) image tokens fused with the mask, for F frames' crops (F, S, S, 3) uint8 and masks
        (F, S, S): the part of the network that depends on one frame alone, so a video's frames can be
        encoded once and shared by every window that contains them. ``features`` (F, tokens, D): the
        frames' ``backbone_features`` already computed (then ``images`` is not read)."""
        c = self.config
        side = c.crop_size // c.patch_size
        if features is None:
            if images is None:
                raise ValueError("encode_frames needs the crops or their backbone features")
            tokens = self.backbone_features(images)
        else:
            tokens = features.reshape(-1, c.tokens_per_frame, c.dim).float()
        mask_patches = nn.functional.adaptive_avg_pool2d(masks.reshape(-1, 1, c.crop_size, c.crop_size).float(), side)
        return self.mask_fusion(torch.cat([tokens, mask_patches.flatten(2).transpose(1, 2)], dim=-1))

    def forward(
        self,
        images,
        masks,
        offsets,
        joints_uv,
        joints_cam,
        centroid,
        scene,
        pairs,
        evidence=None,
        frame_tokens=None,
        features=None,
    ):
        """Predict pair weights, alpha and per-frame residuals for a batch of windows.

        images (B, N, S, S, 3) uint8, masks (B, N, S, S) in [0, 1], offsets (B, N) frame offsets,
        joints_uv (B, N, 21, 2), joints_cam (B, N, 21, 3) metres, centroid (B, N, 3), scene (B, N, C + 21, 5):
        the object-centred cloud and hand joints (``workers.compose.inference.scene_points``), pairs: list of
        (i, j) slot indices, evidence (B, P, F): each pair's cue evidence (``workers.compose.evidence``; needed
        when the config has ``evidence_features``), frame_tokens (B, N, tokens, D): the frames already encoded
        by ``encode_frames`` (then ``images`` and ``masks`` are not read), features (B, N, tokens, D): the
        frames' ``backbone_features`` (then ``images`` is not read). Returns weights (B, P, 21),
        alpha (B, P), delta_unit (B, N, 3): the residual in units of each frame's point spread.
        """
        c = self.config
        batch, frames = offsets.shape[:2]
        tokens = self.encode_frames(images, masks, features) if frame_tokens is None else frame_tokens
        position = sinusoid(offsets, c.dim)
        tokens = tokens.reshape(batch, frames, -1, c.dim) + position[:, :, None]
        count = tokens.shape[2]
        for frame_block, global_block in zip(self.frame_attention, self.global_attention):
            tokens = frame_block(tokens.reshape(batch * frames, count, c.dim)).reshape(batch, frames, count, c.dim)
            tokens = global_block(tokens.reshape(batch, frames * count, c.dim)).reshape(batch, frames, count, c.dim)
        pooled = tokens.mean(dim=2) + self.scene_projection(self.scene_encoder(scene.float()).amax(dim=2))

        relative = (joints_cam - joints_cam[:, :, :1]) * 10.0
        joints = (
            self.joint_input(torch.cat([joints_uv.float(), relative.float()], dim=-1))
            + self.joint_embedding
            + position[:, :, None]
        )
        image_context = tokens.reshape(batch * frames, count, c.dim)
        for cross_block, global_block in zip(self.joint_cross, self.joint_global):
            joints = cross_block(joints.reshape(batch * frames, NUM_JOINTS, c.dim), image_context)
            joints = global_block(joints.reshape(batch, frames * NUM_JOINTS, c.dim)).reshape(
                batch, frames, NUM_JOINTS, c.dim
            )

        first = torch.tensor([i for i, _ in pairs], device=offsets.device)
        second = torch.tensor([j for _, j in pairs], device=offsets.device)
        pair_joints = (joints[:, first] + joints[:, second]) / 2.0
        weights = torch.softmax(self.weight_head(pair_joints).squeeze(-1) / c.tau, dim=-1)
        alpha_inputs = [pooled[:, first], pooled[:, second]]
        if self.evidence_encoder is not None:
            if evidence is None or evidence.shape[-1] != c.evidence_features:
                raise ValueError(f"this network needs each pair's evidence, (B, P, {c.evidence_features})")
            alpha_inputs.append(self.evidence_encoder(evidence.float()))
        alpha = torch.sigmoid(self.alpha_head(torch.cat(alpha_inputs, dim=-1)).squeeze(-1))
        ray = centroid.float() / centroid.float().norm(dim=-1, keepdim=True).clamp_min(1e-9)
        delta_unit = self.translation_head(torch.cat([pooled, self.centroid_encoder(ray)], dim=-1))
        return weights, alpha, delta_unit
