"""Where a pedestrian may be, read off a map estimate: the planner's risk cells.

A cell the ego cannot see is a risk cell when its probability is at least the risk threshold
tau, its probability being what :data:`pasmap.planning.HIDDEN_RULES` says: the fused map's, the
unknown prior 0.5 (the phantom baseline) or 0 (occlusions ignored). Cells inside a tracked car's
footprint are the car, never a pedestrian. Cells the ego sees are never risk cells: a pedestrian
in view is a detection, which the planner takes as a source of its own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.special import expit

from pasmap.lidar import CellState
from pasmap.logodds import probability_from_log_odds
from pasmap.online import MapEstimate

__all__ = ["VehicleBox", "risk_probability", "risk_sources_from_estimate"]

#: A tracked car as the planner needs it: centre x, y [m], heading [rad], length, width [m].
VehicleBox = tuple[float, float, float, float, float]


def risk_probability(
    estimate: MapEstimate, hidden_rule: str, rows: slice = slice(None), cols: slice = slice(None)
) -> NDArray[np.float64]:
    """Per-cell probability of a pedestrian that the planner compares with tau (0 in seen cells).

    ``rows`` and ``cols`` restrict it to a window of the grid.

    Raises
    ------
    ValueError
        For an unknown ``hidden_rule``.
    """
    hidden = estimate.cell_states[rows, cols] == CellState.UNKNOWN
    if hidden_rule == "map":
        return np.where(hidden, probability_from_log_odds(estimate.log_odds[rows, cols]), 0.0)
    if hidden_rule == "phantom":
        return np.where(hidden, 0.5, 0.0)
    if hidden_rule == "free":
        return np.zeros(hidden.shape)
    raise ValueError(f"unknown hidden rule {hidden_rule!r}")


def risk_sources_from_estimate(
    estimate: MapEstimate,
    hidden_rule: str,
    risk_threshold: float,
    vehicles: Sequence[VehicleBox] = (),
    vehicle_margin_m: float = 0.5,
    window_xy_m: tuple[float, float, float, float] | None = None,
) -> NDArray[np.float64]:
    """Centres of the risk cells [m], shape (n, 2), in row-major cell order.

    Parameters
    ----------
    estimate : MapEstimate
    hidden_rule : {"map", "phantom", "free"}
    risk_threshold : float
        tau.
    vehicles : sequence of (x_m, y_m, heading_rad, length_m, width_m)
        Tracked cars; cells whose centre lies inside a footprint grown by ``vehicle_margin_m``
        are not risk cells.
    vehicle_margin_m : float
    window_xy_m : (x_min, x_max, y_min, y_max), optional
        Only cells whose centre lies in this box [m] (the planner's corridor).
    """
    if hidden_rule == "free":
        return np.zeros((0, 2))
    geometry = estimate.geometry
    res = geometry.resolution_m
    (x0, y0), (n_rows, n_cols) = geometry.origin_xy_m, geometry.shape
    row0 = col0 = 0
    rows_, cols_ = slice(None), slice(None)
    if window_xy_m is not None:
        wx0, wx1, wy0, wy1 = window_xy_m
        col0 = min(max(math.floor((wx0 - x0) / res), 0), n_cols)
        row0 = min(max(math.floor((wy0 - y0) / res), 0), n_rows)
        cols_ = slice(col0, min(max(math.ceil((wx1 - x0) / res), 0), n_cols))
        rows_ = slice(row0, min(max(math.ceil((wy1 - y0) / res), 0), n_rows))
    if hidden_rule == "map" and risk_threshold > 0.0:
        # risk_probability's where(hidden, p, 0) >= tau, as (p >= tau) & hidden: a seen cell's 0
        # never reaches a positive tau.
        risky = expit(estimate.log_odds[rows_, cols_]) >= risk_threshold
        risky &= estimate.cell_states[rows_, cols_] == CellState.UNKNOWN
    else:
        risky = risk_probability(estimate, hidden_rule, rows_, cols_) >= risk_threshold
    rows, cols = np.nonzero(risky)
    xy = np.empty((rows.size, 2))
    # x0 + (col + col0 + 0.5) res: the integer plus the half is exact either way round, and a
    # product by 1 is the number itself.
    for out, index, first, start in ((xy[:, 0], cols, col0, x0), (xy[:, 1], rows, row0, y0)):
        centre = np.add(index, first + 0.5, out=out)
        if res != 1.0:
            np.multiply(centre, res, out=centre)
        np.add(start, centre, out=centre)
    if vehicles and xy.shape[0]:
        xy = xy[~_in_footprints(xy, vehicles, vehicle_margin_m)]
    return xy


def _in_footprints(xy: NDArray[np.float64], vehicles: Sequence[VehicleBox], margin_m: float) -> NDArray[np.bool_]:
    """Whether each point lies inside some vehicle's footprint grown by ``margin_m``."""
    if all(v[2] == 0.0 for v in vehicles):
        # Every car along +x (the closed loop's street): the rotation by heading 0 is exact
        # (cos 0 = 1, sin 0 = 0), so the box test needs no rotation and runs for all cars at once.
        if len(vehicles) == 1:
            x, y, _, length, width = vehicles[0]
            inside = np.abs(xy[:, 0] - float(x)) <= length / 2 + margin_m
            inside &= np.abs(xy[:, 1] - float(y)) <= width / 2 + margin_m
            return inside
        box = np.array([(x, y, length / 2 + margin_m, width / 2 + margin_m) for x, y, _, length, width in vehicles])
        dx = xy[:, 0, None] - box[:, 0]
        dy = xy[:, 1, None] - box[:, 1]
        return np.asarray(((np.abs(dx) <= box[:, 2]) & (np.abs(dy) <= box[:, 3])).any(axis=1))
    keep = np.ones(xy.shape[0], dtype=bool)
    for x, y, heading, length, width in vehicles:
        c, s = np.cos(heading), np.sin(heading)
        dx, dy = xy[:, 0] - x, xy[:, 1] - y
        along, across = c * dx + s * dy, -s * dx + c * dy
        keep &= ~((np.abs(along) <= length / 2 + margin_m) & (np.abs(across) <= width / 2 + margin_m))
    return ~keep
