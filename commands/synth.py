"""``compose synth``: render a synthetic corpus with ground truth."""

from __future__ import annotations

from typing import Annotated

import typer

from pipeline.console import OverwriteOption, die, refuse_existing, video_lines


def synth(
    out: Annotated[str, typer.Option(help="output directory (videos + manifest.csv)")],
    videos: Annotated[int, typer.Option(min=1, help="number of clips")] = 3,
    seed: Annotated[int, typer.Option(help="random seed; the same seed gives the same bytes")] = 0,
    frames: Annotated[int, typer.Option(min=2, help="frames per clip")] = 48,
    size: Annotated[str, typer.Option(help="frame size WxH")] = "320x240",
    fps: Annotated[float, typer.Option(min=1, help="frame rate")] = 24.0,
    variety: Annotated[
        str,
        typer.Option(
            help="classic (seven objects, a right hand carrying them) or diverse "
            "(procedural objects; tipping, rolling, pushing, turning in the hand, carrying; "
            "left and right hands; distractors)"
        ),
    ] = "classic",
    workers: Annotated[
        int, typer.Option(min=0, help="processes rendering clips at once (0: one per CPU); any number, same bytes")
    ] = 0,
    overwrite: OverwriteOption = False,
) -> None:
    """Write a small synthetic corpus of videos and its manifest, ready for `compose run`.

    With --overwrite into an existing corpus, files whose bytes are unchanged are left as they are, so
    regenerating the same corpus keeps a run over it cached."""
    from workers.synth import SynthSpec, usable_cpus, write_corpus
    from workers.synth.render import VARIETIES

    refuse_existing(out, overwrite)
    if variety not in VARIETIES:
        die(f"--variety must be one of {', '.join(VARIETIES)}, got {variety!r}")
    try:
        width, height = (int(v) for v in size.lower().split("x"))
    except ValueError:
        die(f"--size must look like 320x240, got {size!r}")
    manifest = write_corpus(
        out,
        SynthSpec(videos=videos, seed=seed, frames=frames, width=width, height=height, fps=fps, variety=variety),
        workers=workers or usable_cpus(),
        on_video=video_lines(videos),
    )
    typer.echo(f"wrote {videos} videos and {manifest}")
