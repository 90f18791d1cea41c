"""The synthetic hand-object corpus: MuJoCo clips of a 21-joint hand grasping, carrying, regrasping
and releasing objects, with exact ground truth (see ``workers.datasets.gt_corpus`` for the layout)."""

from __future__ import annotations

from dataclasses import dataclass

from workers.datasets.gt_corpus import write_gt_corpus
from workers.synth.render import ClipSpec, render_clip


@dataclass(frozen=True)
class SynthSpec:
    videos: int = 3
    seed: int = 0
    frames: int = 48
    width: int = 320
    height: int = 240
    fps: float = 24.0
    variety: str = "classic"
    """``classic`` or ``diverse`` (see ``workers.synth.render``)."""

    def clip(self, index: int) -> ClipSpec:
        return ClipSpec(
            seed=self.seed,
            index=index,
            frames=self.frames,
            width=self.width,
            height=self.height,
            fps=self.fps,
            variety=self.variety,
        )


def write_corpus(out_dir: str, spec: SynthSpec) -> str:
    """Render ``spec.videos`` clips into ``out_dir``; returns the manifest path. Same spec, same bytes."""
    clips = [spec.clip(index) for index in range(spec.videos)]
    videos = (render_clip(clip) for clip in clips)
    if spec.variety == "classic":
        return write_gt_corpus(out_dir, videos, name="synthetic", source=f"compose synth seed={spec.seed}")
    return write_gt_corpus(
        out_dir,
        videos,
        name=f"synthetic-{spec.variety}",
        source=f"compose synth seed={spec.seed} variety={spec.variety}",
    )
