"""The report's per-video figures (PNG bytes), drawn with matplotlib's Agg backend."""

from __future__ import annotations

import io

import numpy as np


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return buffer.getvalue()


def _figure(rows: int, cols: int, size: tuple[float, float]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(rows, cols, figsize=size, squeeze=False)


def trajectory_png(
    time_s: np.ndarray,
    t_xyz: np.ndarray,
    angles_deg: np.ndarray,
    gt_t_xyz: np.ndarray | None = None,
    gt_angles_deg: np.ndarray | None = None,
) -> bytes:
    """Translation x / y / z and rotation (roll / pitch / yaw, relative to the first frame) over time."""
    fig, axes = _figure(1, 2, (10, 3.2))
    for k, (axis, label) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"))):
        axes[0, 0].plot(time_s, t_xyz[:, k], color=label, label=f"{axis}")
        axes[0, 1].plot(time_s, angles_deg[:, k], color=label, label=("roll", "pitch", "yaw")[k])
        if gt_t_xyz is not None:
            axes[0, 0].plot(time_s, gt_t_xyz[:, k], color=label, linestyle="--", linewidth=1)
        if gt_angles_deg is not None:
            axes[0, 1].plot(time_s, gt_angles_deg[:, k], color=label, linestyle="--", linewidth=1)
    axes[0, 0].set(
        title="object translation (camera frame)" + (", dashed: ground truth" if gt_t_xyz is not None else ""),
        xlabel="time (s)",
        ylabel="m",
    )
    axes[0, 1].set(title="object rotation from frame 0", xlabel="time (s)", ylabel="degrees")
    for ax in axes[0]:
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    return _png(fig)


def alpha_png(time_s: np.ndarray, alpha: np.ndarray, thumbnails: list[tuple[float, np.ndarray]]) -> bytes:
    """Alpha (weight of the hand cue) over time, with frame thumbnails above (the paper's alpha figure)."""
    import matplotlib.gridspec as gridspec

    fig, _ = _figure(1, 1, (10, 3.6))
    fig.clf()
    grid = gridspec.GridSpec(2, max(1, len(thumbnails)), height_ratios=[1, 1.6], figure=fig)
    for k, (_, image) in enumerate(thumbnails):
        ax = fig.add_subplot(grid[0, k])
        ax.imshow(image)
        ax.axis("off")
    ax = fig.add_subplot(grid[1, :])
    ax.plot(time_s, alpha, color="tab:purple")
    for t, _ in thumbnails:
        ax.axvline(t, color="grey", linewidth=0.6, linestyle=":")
    ax.set(
        ylim=(-0.02, 1.02),
        xlabel="time (s)",
        ylabel="alpha",
        title="alpha: 0 = object cue (ICP), 1 = hand cue (Procrustes)",
    )
    ax.grid(alpha=0.3)
    return _png(fig)


def weights_png(time_s: np.ndarray, weights: np.ndarray) -> bytes:
    """Heat map of the 21 joint weights over time."""
    fig, axes = _figure(1, 1, (10, 3.0))
    ax = axes[0, 0]
    image = ax.imshow(
        weights.T,
        aspect="auto",
        origin="lower",
        cmap="viridis",
        extent=(float(time_s[0]), float(time_s[-1]) if len(time_s) > 1 else 1.0, -0.5, weights.shape[1] - 0.5),
    )
    ax.set(xlabel="time (s)", ylabel="joint (0 wrist, 4/8/12/16/20 tips)", title="joint weights of the hand cue")
    fig.colorbar(image, ax=ax, fraction=0.03)
    return _png(fig)
