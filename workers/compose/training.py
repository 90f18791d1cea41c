"""Training ComPose on any corpus with ground truth (the library behind ``compose train CONFIG``).

The training config names a run config whose stages produce the network's inputs (decode, mask,
pointmap, hands); the command runs those through the engine first (cached like any run) and hands
each video's inputs and ground truth here (``TrainVideo``). Training draws three-frame windows
a < b < c with gaps from 1..``max_gap`` and supervises the pairs (a, b), (b, c), (a, c) with the
paper's losses (``workers.compose.losses``).

AdamW (lr 1e-4, weight decay 1e-4) with a cosine schedule over all steps, as in the paper. With
``data.colour_augment`` a share of the training windows is recoloured (``recolour``). After every
epoch ``<out>/last/`` holds the model, the optimizer state and the epoch (safetensors and JSON,
never pickles), ``<out>/best/`` the epoch with the lowest ``select`` metric on the validation
videos so far, and ``<out>/metrics.csv`` gains a row; a rerun of the same command resumes from
there. The finished model is ``<out>/model/``: the best epoch (the last one with ``select: last``
or without validation videos), a checkpoint the compose stage loads.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from workers.compose.blind_turns import filled_object_rotations
from workers.compose.checkpoint import CONFIG_FILE, WEIGHTS_FILE, save_checkpoint
from workers.compose.evidence import frame_evidence, pair_evidence
from workers.compose.fusion import fuse_rotations, hand_rotations, translations
from workers.compose.inference import window_tensors
from workers.compose.inputs import VideoInputs
from workers.compose.losses import DRIFT_PAIRS, PAIRS_ABC, compose_loss, drift_loss, geodesic
from workers.compose.network import ComPoseConfig, ComPoseNet
from workers.compose.object_cue import object_rotations
from workers.compose.train_config import DriftSection, TrainConfig
from workers.devices import torch_device

log = logging.getLogger("compose.train")
OPTIMIZER_FILE = "optimizer.safetensors"


@dataclass
class TrainVideo:
    video_id: str
    inputs: VideoInputs
    r_gt: np.ndarray  # (T, 3, 3) T_cam_obj rotations
    t_gt: np.ndarray  # (T, 3)
    usable: np.ndarray  # (T,) hand, object and ground truth all present
    r_obj: dict[tuple[int, int], np.ndarray]  # object cue of every pair a window can use (ICP's, or filled)
    evidence: dict[tuple[int, int], np.ndarray]  # and its cue evidence (len(EVIDENCE_FEATURES),)
    run: int = 0  # which of the training config's runs it came from
    features: np.ndarray | None = None  # (T, tokens, D) float16 frozen-backbone features (memory-mapped) or None


def train_video(
    video_id: str, inputs: VideoInputs, r_gt: np.ndarray, t_gt: np.ndarray, gt_valid: np.ndarray, config: TrainConfig
) -> TrainVideo:
    """One training video: its inputs, ground truth, and the ICP cue of every frame pair a window can use."""
    usable = inputs.hand_ok & inputs.obj_ok & gt_valid
    reach = 2 * config.data.max_gap
    pairs = [
        (i, j)
        for i in range(len(inputs))
        for j in range(i + 1, min(len(inputs), i + reach + 1))
        if usable[i] and usable[j]
    ]
    cues = object_rotations(inputs.points, pairs, config.object_cue, grey=inputs.grey)
    inputs.grey.clear()
    per_frame = frame_evidence(inputs, turns=config.model.fill_blind_turns)
    evidence = pair_evidence(inputs, per_frame, pairs, cues)
    filled = filled_object_rotations(inputs, per_frame, pairs, cues, config.model.fill_blind_turns)
    r_obj = {pair: filled[k] for k, pair in enumerate(pairs) if cues.ok[k]}
    return TrainVideo(
        video_id, inputs, r_gt, t_gt, usable, r_obj, {pair: evidence[k] for k, pair in enumerate(pairs) if cues.ok[k]}
    )


def split_videos(videos: list[TrainVideo], val_videos: int) -> tuple[list[TrainVideo], list[TrainVideo]]:
    """(training, validation) videos: of each run's videos sorted by id, the last ``val_videos`` validate."""
    train, val = [], []
    for run in sorted({v.run for v in videos}):
        ordered = sorted((v for v in videos if v.run == run), key=lambda v: v.video_id)
        held_out = val_videos if len(ordered) > val_videos else 0
        train += ordered[: len(ordered) - held_out]
        val += ordered[len(ordered) - held_out :]
    return train, val


def candidate_windows(video: TrainVideo, max_gap: int) -> np.ndarray:
    """Every (a, b, c) with gaps in 1..max_gap whose frames and three pairs all have both cues."""
    out = []
    for a in range(len(video.inputs)):
        for g1 in range(1, max_gap + 1):
            for g2 in range(1, max_gap + 1):
                b, c = a + g1, a + g1 + g2
                if c < len(video.inputs) and all(p in video.r_obj for p in ((a, b), (b, c), (a, c))):
                    out.append((a, b, c))
    return np.array(out, dtype=np.int64).reshape(-1, 3)


def recolour(images: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """One window's crops (N, S, S, 3) uint8 with one random colour change for all its frames: the
    channels permuted, each scaled by a gain in [0.6, 1.4], and grey in a fifth of the cases.

    A clip's colours identify it, so without this the alpha head learns which training clip it sees
    instead of what makes a cue unreliable (a sphere's shape, a hand moving off the object).
    """
    pixels = (
        images[..., torch.from_numpy(rng.permutation(3))].float() * torch.from_numpy(rng.uniform(0.6, 1.4, 3)).float()
    )
    if rng.uniform() < 0.2:
        pixels = pixels.mean(dim=-1, keepdim=True).expand_as(pixels)
    return pixels.clamp(0, 255).to(torch.uint8)


def with_features(part: dict[str, torch.Tensor], video: TrainVideo, frames: np.ndarray) -> dict[str, torch.Tensor]:
    """``part`` (a ``window_tensors`` dict for (B, N) ``frames``) with the video's cached backbone features."""
    if video.features is not None:
        part["features"] = torch.from_numpy(np.asarray(video.features[frames], dtype=np.float32))
    return part


def _backbone_digest(model: ComPoseNet) -> str:
    import hashlib

    digest = hashlib.sha256(json.dumps(model.config.model_dump(), sort_keys=True).encode())
    for name, tensor in sorted(model.backbone.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


@torch.no_grad()
def cache_frame_features(
    videos: list[TrainVideo], model: ComPoseNet, cache_dir: str, batch_size: int = 32, progress: bool | None = None
) -> list[TrainVideo]:
    """Each video with its frames' frozen-backbone features, computed once per frame and kept in
    ``cache_dir`` as float16 ``.npy`` files (memory-mapped when read), so no window re-encodes a frame and a
    later training run on the same frames (another head recipe, a resumed run) does not run the backbone.

    A file's name is the digest of the backbone (its config and weights) and of the video's crops, so
    another backbone, crop size or margin, or other perception outputs never reuse it.
    """
    import hashlib
    from dataclasses import replace

    from tqdm import tqdm

    device = next(model.parameters()).device
    backbone = _backbone_digest(model)
    os.makedirs(cache_dir, exist_ok=True)
    out, computed = [], 0
    for video in tqdm(
        videos, desc="backbone features", unit="video", disable=None if progress is None else not progress
    ):
        key = hashlib.sha256(backbone.encode() + np.ascontiguousarray(video.inputs.crops).tobytes()).hexdigest()
        path = os.path.join(cache_dir, f"{key[:32]}.npy")
        if not os.path.isfile(path):
            crops = video.inputs.crops
            features = np.concatenate(
                [
                    model.backbone_features(torch.from_numpy(crops[k : k + batch_size]).to(device))
                    .cpu()
                    .numpy()
                    .astype(np.float16)
                    for k in range(0, len(crops), batch_size)
                ]
            )
            partial = f"{path}.{os.getpid()}.partial.npy"
            np.save(partial, features)
            os.replace(partial, path)
            computed += 1
        out.append(replace(video, features=np.load(path, mmap_mode="r")))
    log.info("backbone features: %d videos computed, %d read from %s", computed, len(videos) - computed, cache_dir)
    return out


def batch_tensors(
    samples: list[tuple[TrainVideo, np.ndarray]], augment: float = 0.0, rng: np.random.Generator | None = None
) -> dict[str, torch.Tensor]:
    parts = [
        with_features(window_tensors(video.inputs, frames[None]), video, frames[None]) for video, frames in samples
    ]
    if augment > 0:
        for part in parts:
            if rng.uniform() < augment:
                part["images"] = recolour(part["images"][0], rng)[None]
    batch = {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
    batch["r_obj"] = torch.from_numpy(
        np.stack([[video.r_obj[(int(f[i]), int(f[j]))] for i, j in PAIRS_ABC] for video, f in samples])
    )
    batch["r_gt"] = torch.from_numpy(
        np.stack([[video.r_gt[f[j]] @ video.r_gt[f[i]].T for i, j in PAIRS_ABC] for video, f in samples])
    )
    batch["evidence"] = torch.from_numpy(
        np.stack([[video.evidence[(int(f[i]), int(f[j]))] for i, j in PAIRS_ABC] for video, f in samples])
    )
    batch["t_gt"] = torch.from_numpy(np.stack([video.t_gt[f] for video, f in samples]))
    batch["spread"] = torch.from_numpy(np.stack([video.inputs.spread[f] for video, f in samples]))
    batch["gaps"] = torch.from_numpy(np.stack([np.diff(video.inputs.frame_index[f]) for video, f in samples]))
    return batch


NETWORK_KEYS = ("images", "masks", "offsets", "joints_uv", "joints_cam", "centroid", "scene")


def network_inputs(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The network's keyword inputs from a batch (with the cached backbone features when it has them)."""
    return {k: batch[k] for k in NETWORK_KEYS + (("features",) if "features" in batch else ())}


def forward_batch(model: ComPoseNet, batch: dict[str, torch.Tensor]):
    evidence = batch["evidence"] if model.config.evidence_features else None
    weights, alpha, delta_unit = model(**network_inputs(batch), pairs=PAIRS_ABC, evidence=evidence)
    r_hand = hand_rotations(batch["joints_cam"], weights, PAIRS_ABC)
    r_fused = fuse_rotations(batch["r_obj"], r_hand, alpha.double())
    t_pred, delta = translations(batch["centroid"], batch["spread"], delta_unit.double())
    loss, terms = compose_loss(r_fused, batch["r_gt"], t_pred, batch["t_gt"], delta, batch["spread"], batch["gaps"])
    return loss, terms, r_fused, r_hand, alpha


def candidate_segments(video: TrainVideo, frames: int) -> np.ndarray:
    """Every first frame of ``frames`` consecutive frames whose consecutive pairs all have both cues."""
    ok = np.array([(k, k + 1) in video.r_obj for k in range(len(video.inputs) - 1)], bool)
    run = np.convolve(ok.astype(int), np.ones(frames - 1, int), mode="valid") == frames - 1
    return np.flatnonzero(run)


def segment_batch(
    segments: list[tuple[TrainVideo, int]], frames: int, augment: float = 0.0, rng: np.random.Generator | None = None
) -> dict[str, torch.Tensor]:
    """Network inputs of the (frames - 2) sliding three-frame windows of each segment, their cues and evidence,
    and the true relative rotation of each of the segment's consecutive pairs."""
    parts, r_obj, evidence, steps_gt = [], [], [], []
    for video, start in segments:
        windows = np.arange(start, start + frames - 2)[:, None] + np.arange(3)[None, :]
        part = with_features(window_tensors(video.inputs, windows), video, windows)
        if augment > 0 and rng is not None and rng.uniform() < augment:
            recoloured = recolour(part["images"].reshape(-1, *part["images"].shape[2:]), rng)
            part["images"] = recoloured.reshape(part["images"].shape)
        parts.append(part)
        r_obj.append([[video.r_obj[(int(w[i]), int(w[j]))] for i, j in DRIFT_PAIRS] for w in windows])
        evidence.append([[video.evidence[(int(w[i]), int(w[j]))] for i, j in DRIFT_PAIRS] for w in windows])
        steps_gt.append([video.r_gt[k + 1] @ video.r_gt[k].T for k in range(start, start + frames - 1)])
    batch = {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
    batch["r_obj"] = torch.from_numpy(np.concatenate(r_obj))
    batch["evidence"] = torch.from_numpy(np.concatenate(evidence))
    batch["steps_gt"] = torch.from_numpy(np.stack(steps_gt))
    return batch


def segment_drift(model: ComPoseNet, batch: dict[str, torch.Tensor], segments: int) -> torch.Tensor:
    """The drift loss of a ``segment_batch``: each consecutive pair fused from the window it opens (the last
    pair from the last window's second pair), chained along its segment."""
    evidence = batch["evidence"] if model.config.evidence_features else None
    weights, alpha, _ = model(**network_inputs(batch), pairs=DRIFT_PAIRS, evidence=evidence)
    r_hand = hand_rotations(batch["joints_cam"], weights, DRIFT_PAIRS)
    fused = fuse_rotations(batch["r_obj"], r_hand, alpha.double()).reshape(segments, -1, 2, 3, 3)
    steps = torch.cat([fused[:, :, 0], fused[:, -1:, 1]], dim=1)
    return drift_loss(steps, batch["steps_gt"])


def sample_segments(videos: list[TrainVideo], starts: list[np.ndarray], count: int, rng: np.random.Generator):
    """``count`` segments drawn uniformly over the videos that have any, then over their starts."""
    having = [k for k, s in enumerate(starts) if len(s)]
    if not having:
        return []
    picks = rng.choice(having, count)
    return [(videos[k], int(rng.choice(starts[k]))) for k in picks]


def sample_epoch(videos: list[TrainVideo], windows: list[np.ndarray], per_video: int, rng: np.random.Generator):
    samples = []
    for video, candidates in zip(videos, windows):
        if len(candidates):
            for k in rng.integers(0, len(candidates), per_video):
                samples.append((video, candidates[k]))
    order = rng.permutation(len(samples))
    return [samples[k] for k in order]


def on_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device) for k, v in batch.items()}


def _saved_run(last_dir: str, config: TrainConfig) -> dict | None:
    """The saved state of ``config``'s run in ``last_dir`` (its epoch, step and best), None before the first
    epoch ends; a run there with another recipe is refused."""
    if not os.path.isfile(os.path.join(last_dir, CONFIG_FILE)):
        return None
    with open(os.path.join(last_dir, CONFIG_FILE)) as f:
        saved: dict = json.load(f)
    if not _same_run(saved.get("train") or {}, config):
        raise ValueError(f"{config.out} holds a training run with another config; choose a new `out` or delete it")
    return saved


def _same_run(saved: dict, config: TrainConfig) -> bool:
    """Whether a saved run's config is ``config``'s, whatever device, threads or feature cache either ran with."""
    loose = ("device", "threads")

    def recipe(values: dict) -> dict:
        kept = {k: v for k, v in values.items() if k not in loose}
        kept["data"] = {k: v for k, v in (kept.get("data") or {}).items() if k != "feature_cache"}
        return kept

    return recipe(saved) == recipe(config.model_dump())


@torch.no_grad()
def validate(
    model: ComPoseNet, samples, batch_size: int, segments=(), drift: DriftSection | None = None
) -> dict[str, float]:
    """Mean validation loss terms and pair rotation errors (degrees): fused with the network's alpha, fused
    halfway (alpha = 0.5, the network's joint weights), the object cue and the uniform-weight hand cue; with
    drift ``segments``, their drift (degrees), which also enters the loss with its weight, as in training."""
    if not samples:
        return {}
    model.eval()
    device = next(model.parameters()).device
    sums: dict[str, float] = {}
    for begin in range(0, len(samples), batch_size):
        chunk = samples[begin : begin + batch_size]
        batch = on_device(batch_tensors(chunk), device)
        loss, terms, r_fused, r_hand, alpha = forward_batch(model, batch)
        half = torch.full(alpha.shape, 0.5, dtype=torch.float64, device=device)
        halfway = fuse_rotations(batch["r_obj"], r_hand, half)
        even = torch.full((len(chunk), 3, 21), 1.0 / 21, device=device)
        uniform = hand_rotations(batch["joints_cam"], even, PAIRS_ABC)
        values = {
            "loss": loss,
            **terms,
            "alpha": alpha.mean(),
            "rot_err_fused_deg": torch.rad2deg(geodesic(r_fused, batch["r_gt"])).mean(),
            "rot_err_fixed_half_deg": torch.rad2deg(geodesic(halfway, batch["r_gt"])).mean(),
            "rot_err_object_deg": torch.rad2deg(geodesic(batch["r_obj"], batch["r_gt"])).mean(),
            "rot_err_hand_uniform_deg": torch.rad2deg(geodesic(uniform, batch["r_gt"])).mean(),
        }
        for k, v in values.items():
            sums[k] = sums.get(k, 0.0) + float(v) * len(chunk)
    out = {f"val_{k}": v / len(samples) for k, v in sums.items()}
    if segments and drift is not None:
        values = [
            float(segment_drift(model, on_device(segment_batch(chunk, drift.frames), device), len(chunk)))
            for chunk in (segments[k : k + drift.segments] for k in range(0, len(segments), drift.segments))
        ]
        out["val_drift_deg"] = float(np.degrees(np.mean(values)))
        out["val_loss"] += drift.weight * float(np.mean(values))
    model.train()
    return out


def _save_optimizer(path: str, optimizer: torch.optim.Optimizer) -> None:
    from safetensors.torch import save_file

    state = optimizer.state_dict()
    tensors = {}
    for index, slots in state["state"].items():
        for name, value in slots.items():
            tensors[f"{index}.{name}"] = torch.as_tensor(value).detach().cpu().contiguous()
    save_file(tensors, path, metadata={"param_groups": json.dumps(state["param_groups"])})


def _load_optimizer(path: str, optimizer: torch.optim.Optimizer) -> None:
    from safetensors import safe_open
    from safetensors.torch import load_file

    with safe_open(path, "pt") as f:
        groups = json.loads(f.metadata()["param_groups"])
    state: dict[int, dict] = {}
    for key, value in load_file(path).items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": groups})


def _lr_at(step: int, total: int, base: float) -> float:
    return base * 0.5 * (1.0 + math.cos(math.pi * min(step, total) / max(1, total)))


def train(
    config: TrainConfig, prepare: Callable[[ComPoseConfig], list[TrainVideo]], progress: bool | None = None
) -> str:
    """Train (or resume) as configured on the videos ``prepare(model_config)`` returns (called only when
    there is training left to do); returns the finished checkpoint directory."""
    from tqdm import tqdm

    last_dir = os.path.join(config.out, "last")
    best_dir = os.path.join(config.out, "best")
    saved = _saved_run(last_dir, config)
    if saved is not None and saved["epoch"] >= config.optim.epochs:
        log.info("training already finished (%d epochs)", saved["epoch"])
        return os.path.join(config.out, "model")  # before the network is built: no backbone is loaded for nothing

    torch.manual_seed(config.seed)
    torch.set_num_threads(config.threads)
    model_config = config.model.network_config()
    device = torch.device(torch_device(config.device))
    model = ComPoseNet(model_config).to(device)
    trainable = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=config.optim.lr, weight_decay=config.optim.weight_decay)
    start_epoch, step, best = 0, 0, math.inf
    if saved is not None:
        from safetensors.torch import load_file

        model.load_state_dict(load_file(os.path.join(last_dir, WEIGHTS_FILE)), strict=False)
        _load_optimizer(os.path.join(last_dir, OPTIMIZER_FILE), optimizer)
        start_epoch, step = saved["epoch"], saved["step"]
        best = math.inf if saved.get("best") is None else saved["best"]
        log.info("resuming from %s after epoch %d", last_dir, start_epoch)

    videos = prepare(model_config)
    if model.frozen_backbone:
        if config.data.colour_augment > 0:
            log.info(
                "colour_augment > 0: the frozen backbone encodes each window's recoloured crops (no feature cache)"
            )
        else:
            cache = config.data.feature_cache or os.path.join(config.out, "features")
            videos = cache_frame_features(videos, model, cache, config.optim.batch_size, progress)
    train_videos, val_videos = split_videos(videos, config.data.val_videos)
    train_windows = [candidate_windows(v, config.data.max_gap) for v in train_videos]
    val_windows = [candidate_windows(v, config.data.max_gap) for v in val_videos]
    drifting = config.drift.weight > 0
    train_starts = [candidate_segments(v, config.drift.frames) for v in train_videos] if drifting else []
    val_segments = (
        sample_segments(
            val_videos,
            [candidate_segments(v, config.drift.frames) for v in val_videos],
            4 * config.drift.segments,
            np.random.default_rng([config.seed, 10**6, 2]),
        )
        if drifting
        else []
    )
    if not sum(len(w) for w in train_windows):
        raise ValueError("no training window has both cues and ground truth on all three frames")
    val_samples = sample_epoch(
        val_videos, val_windows, max(1, config.data.windows_per_video // 2), np.random.default_rng([config.seed, 10**6])
    )
    steps_per_epoch = math.ceil(len(train_videos) * config.data.windows_per_video / config.optim.batch_size)
    total_steps = steps_per_epoch * config.optim.epochs
    log.info(
        "%d training videos (%d windows), %d validation videos; %d steps per epoch",
        len(train_videos),
        sum(len(w) for w in train_windows),
        len(val_videos),
        steps_per_epoch,
    )
    metrics_path = os.path.join(config.out, "metrics.csv")
    os.makedirs(config.out, exist_ok=True)
    model.train()
    for epoch in range(start_epoch, config.optim.epochs):
        began = time.monotonic()
        samples = sample_epoch(
            train_videos, train_windows, config.data.windows_per_video, np.random.default_rng([config.seed, epoch])
        )
        colour_rng = np.random.default_rng([config.seed, epoch, 1])
        segment_rng = np.random.default_rng([config.seed, epoch, 2])
        sums: dict[str, float] = {}
        bar = tqdm(
            range(steps_per_epoch),
            desc=f"epoch {epoch + 1}/{config.optim.epochs}",
            unit="step",
            disable=None if progress is None else not progress,
        )
        for k in bar:
            chunk = samples[k * config.optim.batch_size : (k + 1) * config.optim.batch_size]
            if not chunk:
                break
            for group in optimizer.param_groups:
                group["lr"] = _lr_at(step, total_steps, config.optim.lr)
            batch = on_device(batch_tensors(chunk, config.data.colour_augment, colour_rng), device)
            loss, terms, *_ = forward_batch(model, batch)
            segments = (
                sample_segments(train_videos, train_starts, config.drift.segments, segment_rng) if drifting else []
            )
            if segments:
                chains = segment_batch(segments, config.drift.frames, config.data.colour_augment, colour_rng)
                terms["drift"] = segment_drift(model, on_device(chains, device), len(segments))
                loss = loss + config.drift.weight * terms["drift"]
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            step += 1
            for name, value in {"loss": loss, **terms}.items():
                sums[name] = sums.get(name, 0.0) + float(value.detach())
            bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
        row = {
            "epoch": epoch + 1,
            "step": step,
            "lr": _lr_at(step, total_steps, config.optim.lr),
            **{f"train_{k}": v / max(1, steps_per_epoch) for k, v in sums.items()},
            **validate(model, val_samples, config.optim.batch_size, val_segments, config.drift),
            "seconds": time.monotonic() - began,
        }
        if config.select != "last" and row.get(config.select, math.inf) < best:
            best = row[config.select]
            save_checkpoint(best_dir, model, {"train": config.model_dump(), "epoch": epoch + 1, "metrics": row})
        _save_last(last_dir, model, optimizer, config, epoch + 1, step, row, best)
        _append_csv(metrics_path, row)
        log.info(
            "epoch %d: %s", epoch + 1, ", ".join(f"{k} {v:.4g}" for k, v in row.items() if k not in ("epoch", "step"))
        )
    return _publish_model(config, model, last_dir, best_dir)


def _publish_model(config: TrainConfig, model: ComPoseNet, last_dir: str, best_dir: str) -> str:
    """Write ``model/``: the best epoch by ``config.select`` (the last one where no epoch had that metric)."""
    from safetensors.torch import load_file

    chosen = best_dir if config.select != "last" and os.path.isfile(os.path.join(best_dir, CONFIG_FILE)) else last_dir
    if config.select != "last" and chosen == last_dir:
        log.warning("no epoch reported %s (no validation videos?); model/ is the last epoch", config.select)
    with open(os.path.join(chosen, CONFIG_FILE)) as f:
        saved = json.load(f)
    model.load_state_dict(load_file(os.path.join(chosen, WEIGHTS_FILE)), strict=False)
    portable = {**saved["train"], **{k: _relative(saved["train"][k]) for k in ("run", "out")}}
    final = os.path.join(config.out, "model")
    save_checkpoint(
        final,
        model,
        {"train": portable, "metrics": saved["metrics"], "epoch": saved["epoch"], "epochs": config.optim.epochs},
    )
    log.info(
        "model/: epoch %d of %d (%s)",
        saved["epoch"],
        config.optim.epochs,
        "last" if chosen == last_dir else f"best {config.select}",
    )
    return final


def _relative(path: str | list[str]) -> str | list[str]:
    """A path (or each of several) relative to the working directory when it lies below it, so shipped
    checkpoints name no machine."""
    if isinstance(path, list):
        return [str(_relative(p)) for p in path]
    relative = os.path.relpath(path)
    return path if relative.startswith("..") else relative


def _save_last(
    last_dir: str, model, optimizer, config: TrainConfig, epoch: int, step: int, metrics: dict, best: float
) -> None:
    save_checkpoint(
        last_dir,
        model,
        {
            "train": config.model_dump(),
            "epoch": epoch,
            "step": step,
            "metrics": metrics,
            "best": best if math.isfinite(best) else None,
        },
        extra_files={OPTIMIZER_FILE: lambda path: _save_optimizer(path, optimizer)},
    )


def _append_csv(path: str, row: dict) -> None:
    exists = os.path.isfile(path)
    if exists:
        with open(path) as f:
            fields = next(csv.reader(f), list(row))
    else:
        fields = list(row)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=fields, extrasaction="ignore")
    if not exists:
        writer.writeheader()
    writer.writerow(row)
    with open(path, "a", newline="") as f:
        f.write(text.getvalue())  # one write: a reader never sees a header without its row
