"""Locate a crossing band from trajectories: where pedestrians actually cross the vehicles' road.

Nothing is typed in. The road axis is the dominant (axial) direction of moving vehicles, its
lateral extent the central quantiles of their positions across that axis; a pedestrian *crosses*
when their path goes from one side of that extent to the other. The crossing coordinates along
the road form a histogram whose densest cluster is the band: its centre (the middle of a central
quantile interval of the cluster, on the road's centre), width (that interval) and heading
(perpendicular to the road, in the pedestrians' walking sense) make a
:class:`pasmap.trajectory.Crosswalk`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.errors import DataFormatError
from pasmap.geometry import wrap_angle
from pasmap.trajectory import Crosswalk

__all__ = ["CrosswalkInferenceConfig", "CrosswalkEstimate", "crossing_events", "infer_crosswalk"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CrosswalkInferenceConfig:
    """Settings of :func:`infer_crosswalk`.

    Attributes
    ----------
    moving_speed_mps : float
        Vehicle samples slower than this are ignored when finding the road [m/s].
    axis_tolerance_deg : float
        Vehicle samples within this angle of the road axis define its lateral extent [deg].
    lane_quantiles : tuple of float
        Quantiles of the vehicles' lateral positions taken as the road's extent.
    cluster_halfwidth_m : float
        Crossings within this distance of the histogram peak form the band's cluster [m].
    band_quantiles : tuple of float
        Quantiles of the cluster's crossing coordinates that bound the band.
    histogram_bin_m, smoothing_m : float
        Bin width and Gaussian smoothing of the crossing-coordinate histogram [m].
    max_walk_angle_deg : float
        Crossings whose walking direction is further than this from perpendicular to the road
        are ignored [deg] (people walking along the road over a long diagonal).
    min_crossings : int
        Fewer crossings than this is an error: the band would be a guess.
    """

    moving_speed_mps: float = 0.5
    axis_tolerance_deg: float = 20.0
    lane_quantiles: tuple[float, float] = (0.05, 0.95)
    cluster_halfwidth_m: float = 5.0
    band_quantiles: tuple[float, float] = (0.1, 0.9)
    histogram_bin_m: float = 0.5
    smoothing_m: float = 1.0
    max_walk_angle_deg: float = 45.0
    min_crossings: int = 5

    def __post_init__(self) -> None:
        for name in ("moving_speed_mps", "cluster_halfwidth_m", "histogram_bin_m", "smoothing_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CrosswalkInferenceConfig.{name} must be positive")
        for name in ("lane_quantiles", "band_quantiles"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo < hi <= 1.0:
                raise ValueError(f"CrosswalkInferenceConfig.{name} must satisfy 0 <= lo < hi <= 1")
        if not 0 < self.axis_tolerance_deg < 90 or not 0 < self.max_walk_angle_deg <= 90:
            raise ValueError("CrosswalkInferenceConfig angles must lie in (0, 90) degrees")
        if self.min_crossings < 1:
            raise ValueError("CrosswalkInferenceConfig.min_crossings must be >= 1")


@dataclass(frozen=True)
class CrosswalkEstimate:
    """The inferred band and the evidence behind it.

    Attributes
    ----------
    crosswalk : Crosswalk
        The band (centre point, walking direction, width).
    road_heading_rad : float
        Axial direction of the road (vehicles' travel), in [0, pi) [rad].
    road_extent_m : tuple of float
        Lateral extent of the vehicles' lanes, as coordinates along the road normal [m].
    crossing_along_m : ndarray of shape (n,)
        Where each crossing pedestrian crossed, as coordinates along the road axis [m].
    in_band : ndarray of shape (n,), bool
        Which crossings lie inside the inferred band.
    walk_heading_rad : float
        Mean (axial) walking direction of the crossings in the band's cluster [rad].
    """

    crosswalk: Crosswalk
    road_heading_rad: float
    road_extent_m: tuple[float, float]
    crossing_along_m: FloatArray
    in_band: NDArray[np.bool_]
    walk_heading_rad: float = 0.0


def _axial_mode_rad(heading_rad: FloatArray) -> float:
    """Most frequent axial direction (headings modulo pi), by a smoothed 2-degree histogram."""
    axial = np.mod(heading_rad, np.pi)
    counts, edges = np.histogram(axial, bins=90, range=(0.0, np.pi))
    kernel = np.exp(-0.5 * (np.arange(-5, 6) / 2.0) ** 2)
    padded = np.concatenate([counts[-5:], counts, counts[:5]]).astype(float)
    smooth = np.convolve(padded, kernel, mode="same")[5:-5]
    peak = int(np.argmax(smooth))
    centre = 0.5 * (edges[peak] + edges[peak + 1])
    # refine: axial mean (doubled angles) of samples within 10 degrees of the peak
    near = np.abs(wrap_angle(2.0 * (axial - centre))) < np.radians(20.0)
    doubled = 2.0 * axial[near]
    return float(np.mod(0.5 * np.arctan2(np.sin(doubled).mean(), np.cos(doubled).mean()), np.pi))


def crossing_events(
    pedestrian_xy_m: Sequence[FloatArray], normal_xy: FloatArray, extent_m: tuple[float, float]
) -> tuple[FloatArray, FloatArray]:
    """Find where pedestrian paths cross a lateral extent.

    Parameters
    ----------
    pedestrian_xy_m : sequence of ndarray of shape (n_k, 2)
        Pedestrian paths [m].
    normal_xy : ndarray of shape (2,)
        Unit vector across the road.
    extent_m : tuple of float
        ``(lo, hi)`` coordinates along ``normal_xy`` that a crossing must go beyond on both sides [m].

    Returns
    -------
    points_xy_m : ndarray of shape (n, 2)
        Where each crossing passes the middle of the extent [m] (one per traversal).
    direction_rad : ndarray of shape (n,)
        Walking direction of each traversal (from its start to its end) [rad].
    """
    lo, hi = extent_m
    mid = 0.5 * (lo + hi)
    points, directions = [], []
    for xy in pedestrian_xy_m:
        s = xy @ normal_xy
        side = np.where(s < lo, -1, np.where(s > hi, 1, 0))
        outside = np.flatnonzero(side != 0)
        for a, b in zip(outside[:-1], outside[1:], strict=True):
            if side[a] == side[b]:
                continue
            segment = slice(a, b + 1)
            k = a + int(np.argmin(np.abs(s[segment] - mid)))
            points.append(xy[k])
            delta = xy[b] - xy[a]
            directions.append(float(np.arctan2(delta[1], delta[0])))
    return np.asarray(points, dtype=float).reshape(-1, 2), np.asarray(directions, dtype=float)


def infer_crosswalk(
    vehicle_xy_m: Sequence[FloatArray],
    vehicle_heading_rad: Sequence[FloatArray],
    vehicle_speed_mps: Sequence[FloatArray],
    pedestrian_xy_m: Sequence[FloatArray],
    config: CrosswalkInferenceConfig | None = None,
    source: str = "trajectories",
) -> CrosswalkEstimate:
    """Infer the crossing band from vehicle and pedestrian trajectories in one common frame.

    Parameters
    ----------
    vehicle_xy_m, vehicle_heading_rad, vehicle_speed_mps : sequence of ndarray
        Per vehicle: positions (n_k, 2) [m], headings (n_k,) [rad], speeds (n_k,) [m/s].
    pedestrian_xy_m : sequence of ndarray of shape (n_k, 2)
        Pedestrian paths [m].
    config : CrosswalkInferenceConfig, optional
        Thresholds; the defaults suit a two-lane urban road.
    source : str
        Named in error messages.

    Returns
    -------
    CrosswalkEstimate

    Raises
    ------
    DataFormatError
        If there are no moving vehicles or fewer than ``config.min_crossings`` crossings.
    """
    cfg = config or CrosswalkInferenceConfig()
    xy = np.concatenate([np.asarray(v, float).reshape(-1, 2) for v in vehicle_xy_m] or [np.zeros((0, 2))])
    heading = np.concatenate([np.asarray(h, float).ravel() for h in vehicle_heading_rad] or [np.zeros(0)])
    speed = np.concatenate([np.asarray(s, float).ravel() for s in vehicle_speed_mps] or [np.zeros(0)])
    moving = np.abs(speed) > cfg.moving_speed_mps
    if moving.sum() < 2:
        raise DataFormatError(f"{source}: no moving vehicles, cannot find the road to locate a crosswalk")
    road = _axial_mode_rad(heading[moving])
    axis = np.array([np.cos(road), np.sin(road)])
    normal = np.array([-np.sin(road), np.cos(road)])
    aligned = moving & (np.abs(wrap_angle(2.0 * (heading - road))) < np.radians(2.0 * cfg.axis_tolerance_deg))
    lateral = xy[aligned] @ normal
    extent = tuple(float(q) for q in np.quantile(lateral, cfg.lane_quantiles))
    points, direction = crossing_events(pedestrian_xy_m, normal, extent)  # type: ignore[arg-type]
    walk_offset = np.abs(wrap_angle(2.0 * (direction - (road + np.pi / 2)))) / 2.0
    keep = walk_offset <= np.radians(cfg.max_walk_angle_deg)
    points, direction = points[keep], direction[keep]
    if points.shape[0] < cfg.min_crossings:
        raise DataFormatError(
            f"{source}: only {points.shape[0]} pedestrian crossings of the road "
            f"(need {cfg.min_crossings}) to locate a crosswalk"
        )
    along = points @ axis
    lo_edge = along.min() - 3 * cfg.smoothing_m
    n_bins = int(np.ceil((along.max() + 3 * cfg.smoothing_m - lo_edge) / cfg.histogram_bin_m)) + 1
    counts, edges = np.histogram(along, bins=n_bins, range=(lo_edge, lo_edge + n_bins * cfg.histogram_bin_m))
    half = int(np.ceil(3 * cfg.smoothing_m / cfg.histogram_bin_m))
    offsets = np.arange(-half, half + 1) * cfg.histogram_bin_m
    kernel = np.exp(-0.5 * (offsets / cfg.smoothing_m) ** 2)
    smooth = np.convolve(counts.astype(float), kernel, mode="same")
    peak = int(np.argmax(smooth))
    peak_m = 0.5 * (edges[peak] + edges[peak + 1])
    cluster = np.abs(along - peak_m) <= cfg.cluster_halfwidth_m
    band_lo, band_hi = (float(q) for q in np.quantile(along[cluster], cfg.band_quantiles))
    centre_along = 0.5 * (band_lo + band_hi)
    centre_lateral = 0.5 * (extent[0] + extent[1])
    centre = centre_along * axis + centre_lateral * normal
    # The band's edges are lines of constant along-road coordinate (that is how its width was
    # measured), so its centre line is perpendicular to the road; the pedestrians' mean walking
    # direction (axial) is kept as a diagnostic, and picks which of the two senses is reported.
    doubled = 2.0 * direction[cluster]
    walk = float(wrap_angle(0.5 * np.arctan2(np.sin(doubled).mean(), np.cos(doubled).mean())))
    line = road + np.pi / 2
    if np.cos(line - walk) < 0:
        line += np.pi
    width = max(band_hi - band_lo, cfg.histogram_bin_m)
    crosswalk = Crosswalk(
        center_xy_m=(float(centre[0]), float(centre[1])),
        line_heading_rad=float(wrap_angle(line)),
        width_m=float(width),
    )
    in_band = (along >= band_lo) & (along <= band_hi)
    return CrosswalkEstimate(crosswalk, float(road), extent, along, in_band, walk)  # type: ignore[arg-type]
