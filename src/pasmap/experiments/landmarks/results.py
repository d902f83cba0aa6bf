"""Result types of Case 2 shared by the runner, the report and the plots (only the record types below them).

The plots take these plain containers (arrays, names, edges) and never a model or a runner type, so
that nothing in :mod:`pasmap.experiments.landmarks` imports in a circle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.datasets.jaad.records import VehicleAction

__all__ = [
    "ACTIONS",
    "CONTEXT_NAMES",
    "PAPER_TABLE2",
    "FigureData",
    "Scores",
]

#: The camera car's actions, in the row order of the paper's Table II (``VehicleAction`` codes).
ACTIONS: tuple[str, ...] = tuple(a.name.lower() for a in VehicleAction)
#: Paper Table II: (uniform prior, our work, improvement ratio) per action.
PAPER_TABLE2: dict[str, tuple[float, float, float]] = {
    "moving_fast": (0.064, 0.002, -0.963),
    "moving_slow": (0.064, 0.027, -0.569),
    "accelerating": (0.064, 0.067, 0.049),
    "decelerating": (0.064, 0.080, 0.242),
    "stopped": (0.064, 0.257, 3.040),
}
#: Traffic context columns (JAAD ``annotations_traffic``), all observable by the ego car.
CONTEXT_NAMES: tuple[str, ...] = (
    "ped_crossing",
    "ped_sign",
    "stop_sign",
    "traffic_light_red",
    "traffic_light_green",
    "off_street",
)


@dataclass(frozen=True, eq=False)
class Scores:
    """Per test sample: its action code and the posterior's and the prior's mass at its truth.

    Attributes
    ----------
    action : ndarray of int, shape (n,)
    soft, soft_prior : ndarray of shape (n,)
        Scores with the Gaussian (soft) ground truth.
    hard, hard_prior : ndarray of shape (n,)
        Scores with the one-hot (hard) ground truth.
    """

    action: NDArray[np.int64]
    soft: NDArray[np.float64]
    soft_prior: NDArray[np.float64]
    hard: NDArray[np.float64]
    hard_prior: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class FigureData:
    """Everything the Case 2 figures draw, as plain arrays.

    Attributes
    ----------
    x_edges_m, z_edges_m : tuple of float
        Grid edges [m] (lateral, forward).
    stopped : dict of str to ndarray of shape (n_cells,)
        Posteriors for a stopped camera car, by panel title (prior, linear, extended), in order.
    example_xz_m : ndarray of shape (2,) or None
        A typical stopped test sample's position estimate [m].
    by_action : tuple of (str, ndarray, ndarray)
        Per action: its name, the linear and the extended model's posterior over cells.
    samples : str
        The sample selection (``boxes`` or ``nearest``), for the titles.
    """

    x_edges_m: tuple[float, ...]
    z_edges_m: tuple[float, ...]
    stopped: dict[str, NDArray[np.float64]]
    example_xz_m: NDArray[np.float64] | None
    by_action: tuple[tuple[str, NDArray[np.float64], NDArray[np.float64]], ...]
    samples: str = "boxes"
