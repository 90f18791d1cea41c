"""The training config of ``compose train`` (``TrainConfig``), read and checked without torch, so a
mistake in it is reported at once rather than after the seconds torch takes to import."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from workers.compose.object_cue import ObjectCueParams
from workers.devices import Device

if TYPE_CHECKING:
    from workers.compose.network import ComPoseConfig


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ModelSection(Strict):
    preset: str = "cpu"
    evidence: bool = Field(
        False, description="the alpha head also sees each pair's cue evidence (workers.compose.evidence)"
    )
    overrides: dict = Field(default_factory=dict, description="ComPoseConfig fields that replace the preset's")
    fill_blind_turns: bool = Field(
        False,
        description="train on the object cue with the hand's turn about each axis ICP cannot see "
        "(workers/compose/blind_turns.py); the compose stage then fills them too",
    )

    def network_config(self) -> ComPoseConfig:
        from workers.compose.evidence import FEATURES as EVIDENCE_FEATURES
        from workers.compose.network import ComPoseConfig

        extra = {"evidence_features": len(EVIDENCE_FEATURES)} if self.evidence else {}
        return ComPoseConfig.preset_config(self.preset, **{**extra, **self.overrides})


class DataSection(Strict):
    max_gap: int = Field(4, ge=1, description="largest gap (frames) between consecutive frames of a window")
    windows_per_video: int = Field(64, ge=1, description="windows drawn from each training video per epoch")
    val_videos: int = Field(2, ge=0, description="the last N videos (by id) of each run are held out for validation")
    crop_margin: float = Field(1.3, ge=1.0)
    colour_augment: float = Field(
        0.0,
        ge=0,
        le=1,
        description="share of training windows whose colours are randomised (workers.compose.training.recolour)",
    )
    feature_cache: str | None = Field(
        None,
        description="where a frozen backbone's per-frame features are kept (default: <out>/features); "
        "used when colour_augment is 0",
    )


class DriftSection(Strict):
    weight: float = Field(
        0.0, ge=0, description="weight of the drift loss (workers.compose.losses.drift_loss); 0: off, as in the paper"
    )
    frames: int = Field(12, ge=3, description="consecutive frames per drift segment")
    segments: int = Field(4, ge=1, description="drift segments per training step")


class OptimSection(Strict):
    epochs: int = Field(20, ge=1)
    batch_size: int = Field(32, ge=1)
    lr: float = Field(1e-4, gt=0)
    weight_decay: float = Field(1e-4, ge=0)


class TrainConfig(Strict):
    run: str | list[str] = Field(
        description="run config (or several) whose decode / mask / pointmap / hands stages give the inputs"
    )
    out: str = Field(description="training output folder (last/, model/, metrics.csv)")
    seed: int = 0
    threads: int = Field(2, ge=1, description="torch CPU threads")
    device: Device = Field("cpu", description="torch device to train on: cpu, cuda, or auto (CUDA when visible)")
    model: ModelSection = ModelSection()
    data: DataSection = DataSection()
    drift: DriftSection = DriftSection()
    optim: OptimSection = OptimSection()
    object_cue: ObjectCueParams = ObjectCueParams()
    select: str = Field(
        "val_loss",
        description="validation metric (lower is better) whose best epoch becomes model/; 'last' keeps the final epoch",
    )


def load_train_config(path: str) -> TrainConfig:
    from pipeline.config import ConfigError

    try:
        with open(path) as f:
            raw = yaml.safe_load(f) or {}
    except FileNotFoundError:
        raise ConfigError(f"training config {path!r} does not exist") from None
    try:
        config = TrainConfig(**raw)
    except ValidationError as exc:
        details = "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors())
        raise ConfigError(f"{path}: {details}") from None
    base = os.path.dirname(os.path.abspath(path))
    resolve = lambda p: p if os.path.isabs(p) else os.path.normpath(os.path.join(base, p))
    run = [resolve(r) for r in config.run] if isinstance(config.run, list) else resolve(config.run)
    data = config.data
    if data.feature_cache is not None:
        data = data.model_copy(update={"feature_cache": resolve(data.feature_cache)})
    return config.model_copy(update={"run": run, "out": resolve(config.out), "data": data})
