"""``compose import``: convert a public hand-object dataset in its official layout into a corpus with ground truth."""

from __future__ import annotations

from typing import Annotated

import typer

from pipeline.console import OverwriteOption, die, refuse_existing, video_lines
from workers.datasets.common import PAPER_MAX_FRAMES

DATASET_FORMATS = ("dexycb", "ho3d", "oakink", "hoi4d")


def import_dataset(
    dataset: Annotated[str, typer.Argument(help="dexycb, ho3d, oakink or hoi4d")],
    src: Annotated[str, typer.Option(help="the dataset's root directory, in its official layout")],
    out: Annotated[str, typer.Option(help="output corpus directory (manifest.csv, videos/, gt/)")],
    limit: Annotated[int | None, typer.Option(min=1, help="convert at most this many videos")] = None,
    max_frames: Annotated[
        int,
        typer.Option(
            min=0,
            help="a longer sequence keeps every k-th frame, the fewest that leave at most this many "
            "(the paper's 300; 0 keeps every frame)",
        ),
    ] = PAPER_MAX_FRAMES,
    split: Annotated[
        str | None,
        typer.Option(
            help="official split: DexYCB s0..s3 (s3: unseen objects, the paper's), HO-3D train or evaluation, "
            "OakInk split0 (the paper's), split1 or split2"
        ),
    ] = None,
    subset: Annotated[
        str | None,
        typer.Option(help="subset of --split: DexYCB train, val or test; OakInk train+val, train, val or test"),
    ] = None,
    joint_order: Annotated[
        str, typer.Option(help="OakInk hand_j joint order: openpose (manotorch's, the default) or mano")
    ] = "openpose",
    sequences: Annotated[
        str | None,
        typer.Option(help="HOI4D: a list of sequence paths, one per line (its release.txt or test list)"),
    ] = None,
    cameras: Annotated[
        str | None, typer.Option(help="HOI4D: its camera_params folder (default: <src>/camera_params)")
    ] = None,
    handpose: Annotated[
        str | None,
        typer.Option(help="HOI4D: the right-hand pose folder whose tree mirrors the sequences' (<seq>/<frame>.pickle)"),
    ] = None,
    mano: Annotated[
        str | None, typer.Option(help="HOI4D with --handpose: the folder holding MANO_RIGHT.pkl (MANO's licence)")
    ] = None,
    include_articulated: Annotated[
        bool, typer.Option(help="HOI4D and OakInk: keep the articulated object classes the paper leaves out")
    ] = False,
    overwrite: OverwriteOption = False,
) -> None:
    """Convert a public hand-object dataset into a corpus with ground truth that run and eval read."""
    import importlib

    from workers.datasets.gt_corpus import write_gt_corpus

    if dataset not in DATASET_FORMATS:
        die(f"unknown dataset {dataset!r}; choose one of {', '.join(DATASET_FORMATS)}")
    refuse_existing(out, overwrite)
    loader = importlib.import_module(f"workers.datasets.{dataset}")
    options: dict[str, object] = {"limit": limit, "max_frames": max_frames}
    if dataset == "ho3d":
        if subset is not None:
            die("--subset is for DexYCB and OakInk; HO-3D has only --split train or evaluation")
        options["split"] = split or "train"
    elif dataset in ("dexycb", "oakink"):
        options.update(split=split, subset=subset)
    if dataset == "oakink":
        if joint_order not in ("openpose", "mano"):
            die(f"--joint-order {joint_order!r}: choose openpose or mano")
        options.update(joint_order=joint_order, include_articulated=include_articulated)
    elif joint_order != "openpose":
        die("--joint-order is for OakInk only")
    hoi4d_options = dict(sequences=sequences, cameras=cameras, handpose=handpose, mano=mano)
    if dataset == "hoi4d":
        if split is not None or subset is not None:
            die("HOI4D has no --split / --subset: give its release or test list with --sequences")
        options.update(hoi4d_options, include_articulated=include_articulated)
    elif any(v is not None for v in hoi4d_options.values()):
        die("--sequences, --cameras, --handpose and --mano are for HOI4D only")
    elif include_articulated and dataset != "oakink":
        die("--include-articulated is for HOI4D and OakInk only")
    try:
        manifest = write_gt_corpus(out, loader.iter_videos(src, **options), dataset, src, video_lines())
    except (FileNotFoundError, ValueError) as exc:
        die(str(exc))
    typer.echo(f"wrote {manifest}")
