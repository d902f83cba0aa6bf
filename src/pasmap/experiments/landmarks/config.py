"""Case 2 configuration and samples: what a run is, and which JAAD boxes give samples.

Protocol (docs/protocols.md, "Case 2"): a sample is an occluded ``ped``/``pedestrian`` box whose
pinhole position estimate lies in the 15-cell grid (``samples="boxes"``: every such box;
``samples="nearest"``: per frame only the tallest pedestrian box, and only when it is occluded); its
action is the camera car's action in that frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.datasets.jaad import BoxLabel, JaadDataset
from pasmap.errors import PasmapError
from pasmap.landmarks import (
    CameraModel,
    LandmarkGrid,
    gaussian_cell_masses,
    hard_cell_masses,
    position_covariance,
    position_from_box,
)

__all__ = [
    "CONTEXT_MODES",
    "SAMPLE_SELECTIONS",
    "SELECTION_CRITERIA",
    "LandmarkConfig",
    "LandmarkSamples",
    "extract_samples",
]

CONTEXT_MODES: tuple[str, ...] = ("none", "traffic", "traffic_interactions")
SELECTION_CRITERIA: tuple[str, ...] = ("macro_log_gain", "macro_ratio")
SAMPLE_SELECTIONS: tuple[str, ...] = ("boxes", "nearest")


@dataclass(frozen=True)
class LandmarkConfig:
    """Everything that defines a Case 2 run (the defaults are the protocol's values).

    Attributes
    ----------
    seed : int
        First split seed; split ``k`` uses ``seed + k``.
    n_splits : int
        Random 20/80 video splits when there is no separate test set.
    train_fraction : float
        Fraction of videos used for training (paper: 20%).
    focal_px, pedestrian_height_m : float
        Pinhole camera assumptions (focal length [px] at 1920 px width; pedestrian height [m]).
    relative_sigma, isotropic_sigma_m : float
        Ground-truth Gaussian: ``relative_sigma^2 p p^T + isotropic_sigma_m^2 I``.
    x_edges_m, z_edges_m : tuple of float
        Grid edges [m].
    subcell_per_axis : int
        Sub-grid points per axis for the cell likelihood (5 -> 25 points per cell).
    labels : tuple of str
        Box labels that give samples.
    baseline_degree, baseline_C : int, float
        The paper's model: a linear logit (sklearn's default L2 strength on standardised features).
    candidate_degrees, candidate_C, candidate_context : tuple
        Search space of the extended model.
    cv_folds : int
        Grouped (by video) folds inside the training videos for model selection.
    selection_criterion : {"macro_log_gain", "macro_ratio"}
        What the CV maximises, averaged over actions: the mean log gain ``log(score / prior)`` (a
        proper scoring rule; the default) or Table II's improvement ratio of mean scores.
    samples : {"boxes", "nearest"}
        Sample selection: one sample per occluded pedestrian box (``boxes``), or one per frame for
        the frame's tallest (nearest) pedestrian box when that pedestrian is occluded
        (``nearest``). Either way the estimate must lie in the grid.
    """

    seed: int = 0
    n_splits: int = 5
    train_fraction: float = 0.2
    focal_px: float = 900.0
    pedestrian_height_m: float = 1.7
    relative_sigma: float = 0.1
    isotropic_sigma_m: float = 0.3
    x_edges_m: tuple[float, ...] = (-12.5, -7.5, -2.5, 2.5, 7.5, 12.5)
    z_edges_m: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0)
    subcell_per_axis: int = 5
    labels: tuple[str, ...] = ("ped", "pedestrian")
    baseline_degree: int = 1
    baseline_C: float = 1.0
    candidate_degrees: tuple[int, ...] = (1, 2, 3)
    candidate_C: tuple[float, ...] = (0.001, 0.01, 0.1, 1.0)
    candidate_context: tuple[str, ...] = CONTEXT_MODES
    cv_folds: int = 3
    selection_criterion: str = "macro_log_gain"
    samples: str = "boxes"

    def __post_init__(self) -> None:
        if self.n_splits < 1:
            raise PasmapError(f"n_splits must be at least 1, got {self.n_splits}")
        if not 0.0 < self.train_fraction < 1.0:
            raise PasmapError(f"train_fraction must be in (0, 1), got {self.train_fraction}")
        if self.cv_folds < 2:
            raise PasmapError(f"cv_folds must be at least 2, got {self.cv_folds}")
        if self.relative_sigma < 0 or self.isotropic_sigma_m <= 0:
            raise PasmapError("relative_sigma must be >= 0 and isotropic_sigma_m > 0")
        unknown = set(self.labels) - {"ped", "pedestrian", "people"}
        if unknown or not self.labels:
            raise PasmapError(f"labels must be among ped, pedestrian, people; got {self.labels}")
        bad = set(self.candidate_context) - set(CONTEXT_MODES)
        if bad or not self.candidate_context:
            raise PasmapError(f"candidate_context must be among {CONTEXT_MODES}; got {bad}")
        if not self.candidate_degrees or min(self.candidate_degrees) < 1:
            raise PasmapError("candidate_degrees must be positive integers")
        if not self.candidate_C or min(self.candidate_C) <= 0:
            raise PasmapError("candidate_C must be positive")
        if self.selection_criterion not in SELECTION_CRITERIA:
            raise PasmapError(
                f"selection_criterion must be one of {SELECTION_CRITERIA}, got {self.selection_criterion!r}"
            )
        if self.samples not in SAMPLE_SELECTIONS:
            raise PasmapError(f"samples must be one of {SAMPLE_SELECTIONS}, got {self.samples!r}")
        self.camera()  # checks the camera values
        self.grid()  # checks the edges

    def camera(self) -> CameraModel:
        """The pinhole camera model."""
        return CameraModel(focal_px=self.focal_px, pedestrian_height_m=self.pedestrian_height_m)

    def grid(self) -> LandmarkGrid:
        """The grid over the occluded region."""
        return LandmarkGrid(x_edges_m=self.x_edges_m, z_edges_m=self.z_edges_m)


@dataclass(frozen=True, eq=False)
class LandmarkSamples:
    """One row per sample (an occluded pedestrian box inside the grid).

    Attributes
    ----------
    video_ids : tuple of str
        Ids of the source videos; ``video`` indexes into it.
    video, frame, action : ndarray of int, shape (n,)
    xz_m : ndarray of shape (n, 2)
        Position estimates [m].
    context : ndarray of shape (n, len(CONTEXT_NAMES))
        Traffic context of the frame (0/1).
    soft_truth, hard_truth : ndarray of shape (n, n_cells)
        Gaussian cell masses of the estimate, and the one-hot cell holding it.
    """

    video_ids: tuple[str, ...]
    video: NDArray[np.int64]
    frame: NDArray[np.int64]
    action: NDArray[np.int64]
    xz_m: NDArray[np.float64]
    context: NDArray[np.float64]
    soft_truth: NDArray[np.float64]
    hard_truth: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.video.shape[0])

    def subset(self, mask: NDArray[np.bool_]) -> LandmarkSamples:
        """Rows where ``mask`` holds."""
        return LandmarkSamples(
            self.video_ids,
            self.video[mask],
            self.frame[mask],
            self.action[mask],
            self.xz_m[mask],
            self.context[mask],
            self.soft_truth[mask],
            self.hard_truth[mask],
        )


def _tallest_per_frame(
    frame: NDArray[np.int32], height_px: NDArray[np.float64], eligible: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """Mask of the tallest eligible box of each frame (ties: the first in file order).

    Parameters
    ----------
    frame : ndarray of int, shape (n,)
        Frame of each box.
    height_px : ndarray of float, shape (n,)
        Box heights [px]; the tallest is the nearest by the pinhole estimate ``Z = f H / h``.
    eligible : ndarray of bool, shape (n,)
        Boxes that may be chosen (the wanted labels, occluded or not).
    """
    rows = np.flatnonzero(eligible)
    out = np.zeros(frame.shape, dtype=bool)
    if rows.size == 0:
        return out
    # by frame, then height descending, then file order; the first row of each frame wins
    order = rows[np.lexsort((rows, -height_px[rows], frame[rows]))]
    first = np.ones(order.size, dtype=bool)
    first[1:] = frame[order][1:] != frame[order][:-1]
    out[order[first]] = True
    return out


def extract_samples(dataset: JaadDataset, config: LandmarkConfig) -> LandmarkSamples:
    """Samples of the protocol from a loaded dataset (``config.samples`` selects them).

    Raises
    ------
    PasmapError
        When no video gives a sample.
    """
    grid, camera = config.grid(), config.camera()
    wanted = np.array([BoxLabel[name.upper()].value for name in config.labels])
    parts = []
    for index, video in enumerate(dataset.videos):
        boxes = video.boxes
        eligible = np.isin(boxes.label, wanted)
        keep = boxes.occluded & eligible
        if config.samples == "nearest":  # the nearest pedestrian of the frame, if it is occluded
            keep &= _tallest_per_frame(boxes.frame, boxes.height_px, eligible)
        if not keep.any():
            continue
        xz = position_from_box(boxes.ltrb_px[keep], video.width_px, camera)
        frame = boxes.frame[keep].astype(np.int64)
        inside = grid.contains(xz)
        xz, frame = xz[inside], frame[inside]
        context = np.stack(
            [
                video.ped_crossing[frame],
                video.ped_sign[frame],
                video.stop_sign[frame],
                video.traffic_light[frame] == 1,
                video.traffic_light[frame] == 2,
                np.full(frame.shape, video.road_type != "street"),
            ],
            axis=1,
        ).astype(float)
        parts.append((np.full(frame.shape, index), frame, video.action[frame], xz, context))
    if not parts:
        raise PasmapError(f"{dataset.source}: no occluded {'/'.join(config.labels)} box in the grid")
    cols = list(zip(*parts, strict=True))
    xz_m = np.concatenate(cols[3])
    cov = position_covariance(xz_m, config.relative_sigma, config.isotropic_sigma_m)
    return LandmarkSamples(
        video_ids=dataset.video_ids,
        video=np.concatenate(cols[0]).astype(np.int64),
        frame=np.concatenate(cols[1]),
        action=np.concatenate(cols[2]).astype(np.int64),
        xz_m=xz_m,
        context=np.concatenate(cols[4]),
        soft_truth=gaussian_cell_masses(xz_m, cov, grid),
        hard_truth=hard_cell_masses(xz_m, grid),
    )
