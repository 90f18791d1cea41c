"""RRE, RTE, ARE, ATE, TCC_R and TCC_T exactly as the paper's appendix defines them.

Alignment before scoring, as in the paper:
- rotations: the first frame is aligned. A template-free tracker's object frame is arbitrary, so
  the prediction is re-expressed in the ground truth's object frame: ``R_i <- R_i R_0^T R_gt,0``;
- translations: Umeyama with scale over the whole trajectory (``t_i <- s R t_i + t``), which absorbs
  the unknown metric scale of monocular reconstructions and any reference-frame offset.

With ``dR_i = R_i^T R_(i+1)`` and ``dt_i = t_(i+1) - t_i`` over N frames:
``RRE = mean_i angle(dR_i^T dR^_i)``, ``RTE = mean_i ||dt_i - dt^_i||``, ``ARE = mean_i angle(R_i^T R^_i)``,
``ATE = sqrt(mean_i ||t_i - t^_i||^2)``; TCC is the Pearson correlation of the per-frame changes
(rotation vectors log(dR) and dt), averaged over the axes x, y, z. An axis along which either
sequence does not vary has no defined correlation and is left out of that average.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np

from workers.geometry.alignment import umeyama
from workers.geometry.rotations import matrix_to_rotvec, rotation_angle

METRIC_NAMES = ("rre_deg", "rte", "are_deg", "ate", "tcc_r", "tcc_t")


@dataclass(frozen=True)
class TrajectoryErrors:
    rre_deg: float
    rte: float
    are_deg: float
    ate: float
    tcc_r: float
    tcc_t: float
    frames: int

    def as_dict(self) -> dict:
        return asdict(self)


def align_rotations_first_frame(r_pred: np.ndarray, r_gt: np.ndarray) -> np.ndarray:
    """(N, 3, 3) predicted rotations re-expressed so that frame 0 matches the ground truth."""
    offset = r_pred[0].T @ r_gt[0]
    return r_pred @ offset


def align_translations(t_pred: np.ndarray, t_gt: np.ndarray) -> np.ndarray:
    """(N, 3) predicted translations after Umeyama Sim(3) alignment onto the ground truth."""
    if len(t_pred) < 2:
        return t_pred + (t_gt.mean(axis=0) - t_pred.mean(axis=0))
    scale, rotation, translation = umeyama(t_pred, t_gt, with_scale=True)
    return scale * t_pred @ rotation.T + translation


def relative_rotations(r: np.ndarray) -> np.ndarray:
    """dR_i = R_i^T R_(i+1) for (N, 3, 3) -> (N - 1, 3, 3)."""
    return np.swapaxes(r[:-1], -1, -2) @ r[1:]


def rre_deg(r_gt: np.ndarray, r_pred: np.ndarray) -> float:
    d_gt, d_pred = relative_rotations(r_gt), relative_rotations(r_pred)
    return float(np.degrees(rotation_angle(np.swapaxes(d_gt, -1, -2) @ d_pred)).mean()) if len(d_gt) else float("nan")


def rte(t_gt: np.ndarray, t_pred: np.ndarray) -> float:
    d_gt, d_pred = np.diff(t_gt, axis=0), np.diff(t_pred, axis=0)
    return float(np.linalg.norm(d_gt - d_pred, axis=1).mean()) if len(d_gt) else float("nan")


def are_deg(r_gt: np.ndarray, r_pred: np.ndarray) -> float:
    return float(np.degrees(rotation_angle(np.swapaxes(r_gt, -1, -2) @ r_pred)).mean())


def ate(t_gt: np.ndarray, t_pred: np.ndarray) -> float:
    return float(np.sqrt((np.linalg.norm(t_gt - t_pred, axis=1) ** 2).mean()))


def _axis_correlation(pred: np.ndarray, gt: np.ndarray) -> float:
    values = []
    for d in range(pred.shape[1]):
        a, b = pred[:, d], gt[:, d]
        if len(a) < 2 or np.ptp(a) <= 1e-12 or np.ptp(b) <= 1e-12:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            values.append(float(np.corrcoef(a, b)[0, 1]))
    return float(np.mean(values)) if values else float("nan")


def tcc_r(r_gt: np.ndarray, r_pred: np.ndarray) -> float:
    return _axis_correlation(matrix_to_rotvec(relative_rotations(r_pred)), matrix_to_rotvec(relative_rotations(r_gt)))


def tcc_t(t_gt: np.ndarray, t_pred: np.ndarray) -> float:
    return _axis_correlation(np.diff(t_pred, axis=0), np.diff(t_gt, axis=0))


def trajectory_errors(r_pred: np.ndarray, t_pred: np.ndarray, r_gt: np.ndarray, t_gt: np.ndarray) -> TrajectoryErrors:
    """All six metrics for one trajectory, after the paper's alignment. Inputs: (N, 3, 3) and (N, 3)."""
    r_pred, r_gt = np.asarray(r_pred, np.float64), np.asarray(r_gt, np.float64)
    t_pred, t_gt = np.asarray(t_pred, np.float64), np.asarray(t_gt, np.float64)
    if len(r_pred) != len(r_gt) or len(t_pred) != len(t_gt) or len(r_pred) != len(t_pred) or len(r_pred) == 0:
        raise ValueError(f"trajectories must have the same non-zero length, got {len(r_pred)} and {len(r_gt)} frames")
    r_aligned = align_rotations_first_frame(r_pred, r_gt)
    t_aligned = align_translations(t_pred, t_gt)
    return TrajectoryErrors(
        rre_deg=rre_deg(r_gt, r_aligned),
        rte=rte(t_gt, t_aligned),
        are_deg=are_deg(r_gt, r_aligned),
        ate=ate(t_gt, t_aligned),
        tcc_r=tcc_r(r_gt, r_aligned),
        tcc_t=tcc_t(t_gt, t_aligned),
        frames=len(r_pred),
    )
