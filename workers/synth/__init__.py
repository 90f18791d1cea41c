"""The synthetic hand-object corpus: MuJoCo clips of a 21-joint hand grasping, carrying, regrasping
and releasing objects, with exact ground truth (see ``workers.datasets.gt_corpus`` for the layout)."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import partial

from workers.datasets.gt_corpus import OnVideo, publish_gt_corpus, write_gt_video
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


def write_corpus(out_dir: str, spec: SynthSpec, workers: int = 1, on_video: OnVideo | None = None) -> str:
    """Render ``spec.videos`` clips into ``out_dir``; returns the manifest path. Same spec, same bytes, with
    any number of ``workers`` (processes, each rendering whole clips: a clip depends on its seed and index
    only). ``on_video`` gets each clip's manifest row as it is written, in order."""
    clips = [spec.clip(index) for index in range(spec.videos)]
    name = "synthetic" if spec.variety == "classic" else f"synthetic-{spec.variety}"
    source = f"compose synth seed={spec.seed}" + ("" if spec.variety == "classic" else f" variety={spec.variety}")
    workers = max(1, min(workers, len(clips)))

    def write_videos(staging: str) -> Iterator[dict]:
        if workers == 1:
            yield from (render_into(staging, clip) for clip in clips)
            return
        # spawn, not fork: a forked child would share the parent's OpenGL and MuJoCo state
        spawn = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=spawn, initializer=one_render_thread) as pool:
            yield from pool.map(partial(render_into, staging), clips)

    return publish_gt_corpus(out_dir, write_videos, name, source, on_video)


def usable_cpus() -> int:
    """The CPUs this process may run on: its affinity where the system has one (Linux), else the machine's."""
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity else os.cpu_count() or 1


def one_render_thread() -> None:
    """In a worker process, before Mesa loads: one llvmpipe thread. Its default, a thread per CPU, makes one
    process per CPU contend (2 processes on 2 cores at 640x480: 5.3 frames/s with one thread each, 4.9 with the
    default; one process alone 3.9, bench/synth_generation.py)."""
    os.environ.setdefault("LP_NUM_THREADS", "1")


def render_into(staging: str, clip: ClipSpec) -> dict:
    """Render one clip into the staging folder; its manifest row (in this process or a worker's)."""
    return write_gt_video(staging, render_clip(clip))
