"""What the simulated driver can see, and contact tests: line of sight past static occluders.

The driver's sight line to a pedestrian disc is blocked by the bus-stop rectangle. This module has a
vectorised form (for analysis and tests) and a scalar form for the simulator's per-step loop, where
numpy's per-call overhead would dominate; the two are tested against each other.
It deliberately does not use the mapping package's ray caster.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.geometry import Rectangle, body_from_world_points, world_from_body_points

__all__ = [
    "disc_visible",
    "disc_visible_scalar",
    "driver_eye_xy",
    "rectangle_disc_overlap",
    "segment_hits_box_scalar",
    "segments_hit_rectangle",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_EPS = 1e-12


def segments_hit_rectangle(start_xy_m: ArrayLike, end_xy_m: ArrayLike, rect: Rectangle) -> BoolArray:
    """Whether segments touch or cross an oriented rectangle (Liang-Barsky slab clipping).

    Parameters
    ----------
    start_xy_m, end_xy_m : array_like of shape (..., 2)
        Segment endpoints in the world frame [m]; broadcast against each other.
    rect : Rectangle
        The occluder.

    Returns
    -------
    ndarray of bool, shape (...)
        True where some point of the segment lies in the closed rectangle.
    """
    p0 = body_from_world_points(start_xy_m, rect.center_x_m, rect.center_y_m, rect.heading_rad)
    p1 = body_from_world_points(end_xy_m, rect.center_x_m, rect.center_y_m, rect.heading_rad)
    p0, p1 = np.broadcast_arrays(p0, p1)
    d = p1 - p0
    half = np.array([rect.length_m / 2.0, rect.width_m / 2.0])
    t_lo = np.zeros(p0.shape[:-1])
    t_hi = np.ones(p0.shape[:-1])
    hit = np.ones(p0.shape[:-1], dtype=bool)
    for axis in range(2):
        da = d[..., axis]
        pa = p0[..., axis]
        parallel = np.abs(da) < _EPS
        hit &= ~(parallel & (np.abs(pa) > half[axis]))
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (-half[axis] - pa) / da
            tb = (half[axis] - pa) / da
        t_enter = np.where(parallel, -np.inf, np.minimum(ta, tb))
        t_exit = np.where(parallel, np.inf, np.maximum(ta, tb))
        t_lo = np.maximum(t_lo, t_enter)
        t_hi = np.minimum(t_hi, t_exit)
    return hit & (t_lo <= t_hi)


def _disc_sample_points(eye_xy_m: FloatArray, center_xy_m: FloatArray, radius_m: float) -> FloatArray:
    """Centre and the two points of the disc's rim seen side-on from the eye, shape (..., 3, 2)."""
    v = center_xy_m - eye_xy_m
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    n = np.stack([-v[..., 1], v[..., 0]], axis=-1) / np.maximum(norm, _EPS)
    return np.stack([center_xy_m, center_xy_m + radius_m * n, center_xy_m - radius_m * n], axis=-2)


def disc_visible(
    eye_xy_m: ArrayLike, center_xy_m: ArrayLike, radius_m: float, occluders: Sequence[Rectangle]
) -> BoolArray:
    """Whether a disc (a pedestrian) is visible from an eye point past rectangular occluders.

    The disc counts as visible when the sight line to its centre or to either rim point seen
    side-on (centre +/- radius, perpendicular to the sight line) misses every occluder.

    Parameters
    ----------
    eye_xy_m, center_xy_m : array_like of shape (..., 2)
        Eye and disc centre in the world frame [m]; broadcast against each other.
    radius_m : float
        Disc radius [m].
    occluders : sequence of Rectangle
        Static occluders (the bus stop).

    Returns
    -------
    ndarray of bool, shape (...)
    """
    eye = np.asarray(eye_xy_m, dtype=float)
    centre = np.asarray(center_xy_m, dtype=float)
    eye, centre = np.broadcast_arrays(eye, centre)
    samples = _disc_sample_points(eye, centre, radius_m)
    eye3 = np.broadcast_to(eye[..., None, :], samples.shape)
    clear = np.ones(samples.shape[:-1], dtype=bool)
    for rect in occluders:
        clear &= ~segments_hit_rectangle(eye3, samples, rect)
    return np.any(clear, axis=-1)


def segment_hits_box_scalar(
    x0: float, y0: float, x1: float, y1: float, xmin: float, xmax: float, ymin: float, ymax: float
) -> bool:
    """Scalar, axis-aligned form of :func:`segments_hit_rectangle` (closed box) for the inner loop."""
    t_lo, t_hi = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    if abs(dx) < _EPS:
        if x0 < xmin or x0 > xmax:
            return False
    else:
        ta, tb = (xmin - x0) / dx, (xmax - x0) / dx
        if ta > tb:
            ta, tb = tb, ta
        t_lo, t_hi = max(t_lo, ta), min(t_hi, tb)
        if t_lo > t_hi:
            return False
    if abs(dy) < _EPS:
        return ymin <= y0 <= ymax
    ta, tb = (ymin - y0) / dy, (ymax - y0) / dy
    if ta > tb:
        ta, tb = tb, ta
    return max(t_lo, ta) <= min(t_hi, tb)


def disc_visible_scalar(
    ex: float,
    ey: float,
    px: float,
    py: float,
    radius_m: float,
    boxes: Sequence[tuple[float, float, float, float]],
) -> bool:
    """Scalar form of :func:`disc_visible` for axis-aligned boxes ``(xmin, xmax, ymin, ymax)``."""
    vx, vy = px - ex, py - ey
    norm = math.hypot(vx, vy)
    nx, ny = (-vy / norm, vx / norm) if norm > _EPS else (0.0, 0.0)
    for sx, sy in (
        (px, py),
        (px + radius_m * nx, py + radius_m * ny),
        (px - radius_m * nx, py - radius_m * ny),
    ):
        if not any(segment_hits_box_scalar(ex, ey, sx, sy, *box) for box in boxes):
            return True
    return False


def driver_eye_xy(
    x_m: ArrayLike, y_m: ArrayLike, heading_rad: ArrayLike, eye_offset_m: tuple[float, float]
) -> FloatArray:
    """World position of the driver's eye for car poses (any broadcastable shape) -> (..., 2) [m]."""
    return world_from_body_points(np.asarray(eye_offset_m, dtype=float), x_m, y_m, heading_rad)


def rectangle_disc_overlap(
    center_xy_m: ArrayLike,
    heading_rad: ArrayLike,
    length_m: float,
    width_m: float,
    disc_xy_m: ArrayLike,
    radius_m: float,
) -> BoolArray:
    """Whether oriented rectangles (car footprints) and discs (pedestrians) overlap.

    Parameters
    ----------
    center_xy_m : array_like of shape (..., 2)
        Rectangle centres [m].
    heading_rad : array_like of shape (...)
        Rectangle headings [rad].
    length_m, width_m : float
        Rectangle extent [m].
    disc_xy_m : array_like of shape (..., 2)
        Disc centres [m].
    radius_m : float
        Disc radius [m].

    Returns
    -------
    ndarray of bool, shape (...)
    """
    c = np.asarray(center_xy_m, dtype=float)
    local = body_from_world_points(disc_xy_m, c[..., 0], c[..., 1], heading_rad)
    qx = np.clip(local[..., 0], -length_m / 2, length_m / 2)
    qy = np.clip(local[..., 1], -width_m / 2, width_m / 2)
    return (local[..., 0] - qx) ** 2 + (local[..., 1] - qy) ** 2 < radius_m**2
