"""mask ``sam3``: SAM 3 through transformers' ``Sam3VideoModel``, text-prompted, the object picked at the hand.

The detector finds every instance of the text on every frame and the tracker links them into
tracks; the track kept is the one whose mask centroid is nearest the hand's grasp centre (median over
the frames where both are seen), as the paper picks the candidate instance nearest the hand. The
text is ``text`` or, when unset, the object phrase of the video's prompt (the words after its last
article: "pick up the red mug" -> "red mug"). The detector runs on every frame, so one forward pass
covers the video in both directions of time.

The hand comes from the hands stage. Checkpoints are a local directory saved with ``save_pretrained``
or a hub id, loaded once per worker. The official ``sam3`` package's video predictor needs CUDA; these
transformers classes also run on the CPU (slowly: use a GPU worker, ``executor.stages.mask.num_gpus:
1``, for real footage). The stage drops masks under ``min_area_px``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from pipeline.corpus import VideoItem
from pipeline.stage import StageError
from workers.geometry.hand import grasp_centre
from workers.pretrained import PretrainedParams, load_backend_model
from workers.prompts import object_phrase
from workers.tracks import Frames, HandTrack, MaskTrack

MODEL_KEY = "stages.mask.backend.model"


class Params(PretrainedParams):
    name: Literal["sam3"] = "sam3"
    model: str = Field("facebook/sam3", description="SAM 3 checkpoint: a local directory or a hub id")
    text: str | None = Field(
        None, description="what to segment (a noun phrase); default: the object phrase of the video's prompt"
    )


def mask_centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()]) if len(xs) else np.full(2, np.nan)


def nearest_track(
    centroids: dict[int, np.ndarray], hand_points: np.ndarray, scores: dict[int, np.ndarray]
) -> int | None:
    """The track whose centroid is nearest the hand: the smallest median distance (pixels) over the
    frames where both are seen. Tracks never seen with the hand rank after those, by mean score.

    centroids[id] (T, 2) and hand_points (T, 2) hold NaN where unseen; scores[id] (T,).
    """
    ranked = []
    for track, centre in centroids.items():
        both = np.isfinite(centre[:, 0]) & np.isfinite(hand_points[:, 0])
        if both.any():
            ranked.append((0, float(np.median(np.linalg.norm(centre[both] - hand_points[both], axis=1))), track))
        else:
            ranked.append((1, -float(np.nanmean(scores[track])) if np.isfinite(scores[track]).any() else 0.0, track))
    return min(ranked)[2] if ranked else None


class Backend:
    def __init__(self, params: Params):
        self.params = params
        self.device, self.model, self.processor = load_backend_model(
            params, "Sam3VideoModel", "Sam3VideoProcessor", "SAM 3 video model", MODEL_KEY
        )

    def tracks(
        self, images: list[np.ndarray], text: str
    ) -> tuple[dict[int, list], dict[int, np.ndarray], dict[int, np.ndarray]]:
        """Every track SAM 3 finds for ``text``: per object id and frame, a bit-packed mask (or None), a
        score and the mask's centroid (NaN where the track is absent)."""
        import torch

        count = len(images)
        session = self.processor.init_video_session(video=images, inference_device=self.device, dtype=torch.float32)
        session = self.processor.add_text_prompt(session, text)
        masks: dict[int, list] = {}
        scores: dict[int, np.ndarray] = {}
        centroids: dict[int, np.ndarray] = {}
        with torch.inference_mode():
            for output in self.model.propagate_in_video_iterator(inference_session=session):
                frame = self.processor.postprocess_outputs(session, output)
                for track, score, mask in zip(
                    frame["object_ids"].tolist(), frame["scores"].tolist(), frame["masks"].cpu().numpy()
                ):
                    masks.setdefault(track, [None] * count)[output.frame_idx] = np.packbits(mask)
                    scores.setdefault(track, np.full(count, np.nan))[output.frame_idx] = score
                    centroids.setdefault(track, np.full((count, 2), np.nan))[output.frame_idx] = mask_centroid(mask)
        return masks, scores, centroids

    def segment(self, video: VideoItem, frames: Frames, hands: HandTrack) -> MaskTrack:
        text = self.params.text or object_phrase(video.prompt)
        if not text:
            raise StageError(
                "no_prompt",
                f"video {video.video_id!r} has no prompt to name the object; set "
                "stages.mask.backend.text (for example 'mug') or give the video a prompt in the manifest",
            )
        images = frames.images
        shape = images[0].shape[:2]
        hand_points = np.array(
            [
                grasp_centre(j) if (j := hands.joints_px_at(k)) is not None else [np.nan, np.nan]
                for k in range(len(images))
            ]
        )
        packed, scores, centroids = self.tracks(images, text)
        unpack = lambda bits: np.unpackbits(bits, count=shape[0] * shape[1]).reshape(shape).astype(bool)
        chosen = nearest_track(centroids, hand_points, scores)
        if chosen is None:
            return MaskTrack.empty(len(images))
        masks = [unpack(m) if m is not None else None for m in packed[chosen]]
        return MaskTrack(masks, np.array([float(s) if np.isfinite(s) else 0.0 for s in scores[chosen]]))
