"""mask ``sam2``: SAM 2 through transformers' ``Sam2VideoModel``, point-prompted at the hand.

On the frame where the hand is detected most confidently, a positive point at the grasp centre and a
negative one at the wrist prompt the object (SAM 2's multimask output keeps its best candidate); the
mask is then propagated forward and backward from that frame. Frames where SAM 2's object score says
the object is absent get no mask. The hand comes from the hands stage; the checkpoint is a local
directory saved with ``save_pretrained`` or a hub id, loaded once per worker.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from pipeline.corpus import VideoItem
from workers.backends.mask.sam3 import MODEL_KEY
from workers.geometry.hand import grasp_centre
from workers.pretrained import PretrainedParams, load_backend_model
from workers.tracks import Frames, HandTrack, MaskTrack


class Params(PretrainedParams):
    name: Literal["sam2"] = "sam2"
    model: str = Field("facebook/sam2.1-hiera-tiny", description="SAM 2 checkpoint: a local directory or a hub id")


class Backend:
    def __init__(self, params: Params):
        self.params = params
        self.device, self.model, self.processor = load_backend_model(
            params, "Sam2VideoModel", "Sam2VideoProcessor", "SAM 2 video model", MODEL_KEY
        )

    def propagate(
        self, images: list[np.ndarray], frame: int, points: np.ndarray, labels: list[int]
    ) -> list[tuple[np.ndarray | None, float]]:
        """Prompt ``points`` (K, 2) pixels with ``labels`` (1 object, 0 not) on ``frame``, then propagate
        both ways: per frame the mask (None where SAM 2 scores the object absent) and the object score."""
        import torch

        height, width = images[0].shape[:2]
        session = self.processor.init_video_session(video=images, inference_device=self.device, dtype=torch.float32)
        self.processor.add_inputs_to_inference_session(
            inference_session=session,
            frame_idx=frame,
            obj_ids=1,
            input_points=[[points.tolist()]],
            input_labels=[[list(labels)]],
        )
        results: list[tuple[np.ndarray | None, float]] = [(None, 0.0)] * len(images)
        with torch.inference_mode():
            self.model(inference_session=session, frame_idx=frame)
            for reverse in (False, True):
                for output in self.model.propagate_in_video_iterator(session, start_frame_idx=frame, reverse=reverse):
                    mask = self.processor.post_process_masks(
                        [output.pred_masks], original_sizes=[[height, width]], binarize=True
                    )[0]
                    score = float(torch.sigmoid(output.object_score_logits.float()).reshape(-1)[0])
                    results[output.frame_idx] = (mask[0, 0].cpu().numpy() if score >= 0.5 else None, score)
        return results

    def segment(self, video: VideoItem, frames: Frames, hands: HandTrack) -> MaskTrack:
        images = frames.images
        seen = [k for k in range(len(images)) if hands.joints_px_at(k) is not None]
        if not seen:
            return MaskTrack.empty(len(images))
        anchor = max(seen, key=lambda k: hands.score[k])
        joints = hands.joints_px[anchor]
        results = self.propagate(images, anchor, np.stack([grasp_centre(joints), joints[0]]), [1, 0])
        return MaskTrack([m for m, _ in results], np.array([s for _, s in results]))
