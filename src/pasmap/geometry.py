"""Planar geometry: SE(2) poses, point transforms, angle wrapping and oriented rectangles.

Pure functions on numpy arrays; nothing here knows about grids, sensors or agents.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Pose2D",
    "Rectangle",
    "body_from_world_points",
    "wrap_angle",
    "world_from_body_points",
]

FloatArray = NDArray[np.float64]


def wrap_angle(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angles to [-pi, pi).

    Parameters
    ----------
    angle_rad : array_like
        Angles in radians, any shape.

    Returns
    -------
    ndarray
        Same shape, wrapped to [-pi, pi).
    """
    a = np.asarray(angle_rad, dtype=float)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def world_from_body_points(
    points_xy_m: ArrayLike, x_m: ArrayLike, y_m: ArrayLike, heading_rad: ArrayLike
) -> FloatArray:
    """Transform points from a body frame (x forward, y left) into the world frame.

    Parameters
    ----------
    points_xy_m : array_like of shape (..., 2)
        Points in the body frame [m].
    x_m, y_m, heading_rad : array_like
        Body pose in the world; broadcast against ``points_xy_m[..., 0]``.

    Returns
    -------
    ndarray of shape (..., 2)
        The points in the world frame [m].
    """
    p = np.asarray(points_xy_m, dtype=float)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    x = c * p[..., 0] - s * p[..., 1] + x_m
    y = s * p[..., 0] + c * p[..., 1] + y_m
    return np.stack([x, y], axis=-1)


def body_from_world_points(
    points_xy_m: ArrayLike, x_m: ArrayLike, y_m: ArrayLike, heading_rad: ArrayLike
) -> FloatArray:
    """Inverse of :func:`world_from_body_points`."""
    p = np.asarray(points_xy_m, dtype=float)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    dx = p[..., 0] - x_m
    dy = p[..., 1] - y_m
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


@dataclass(frozen=True)
class Pose2D:
    """A pose in SE(2): position [m] and heading [rad] (counter-clockwise from +x)."""

    x_m: float
    y_m: float
    heading_rad: float

    def world_from_body(self, points_xy_m: ArrayLike) -> FloatArray:
        """Body-frame points -> world frame (see :func:`world_from_body_points`)."""
        return world_from_body_points(points_xy_m, self.x_m, self.y_m, self.heading_rad)

    def body_from_world(self, points_xy_m: ArrayLike) -> FloatArray:
        """World-frame points -> body frame (see :func:`body_from_world_points`)."""
        return body_from_world_points(points_xy_m, self.x_m, self.y_m, self.heading_rad)


@dataclass(frozen=True)
class Rectangle:
    """An oriented rectangle (vehicle footprint, bus stop, ...).

    Attributes
    ----------
    center_x_m, center_y_m : float
        Centre in the world frame [m].
    length_m : float
        Extent along ``heading_rad`` [m].
    width_m : float
        Extent across ``heading_rad`` [m].
    heading_rad : float
        Orientation of the length axis [rad].
    """

    center_x_m: float
    center_y_m: float
    length_m: float
    width_m: float
    heading_rad: float = 0.0

    def __post_init__(self) -> None:
        if not (self.length_m > 0 and self.width_m > 0):
            raise ValueError(f"Rectangle needs positive length and width, got {self.length_m} x {self.width_m} m")

    def corners_xy_m(self) -> FloatArray:
        """Corners in the world frame, counter-clockwise, shape (4, 2) [m]."""
        hl, hw = self.length_m / 2.0, self.width_m / 2.0
        body = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        return world_from_body_points(body, self.center_x_m, self.center_y_m, self.heading_rad)

    def segments_xy_m(self) -> FloatArray:
        """The four edges as segments, shape (4, 2, 2): [edge, endpoint, xy] [m]."""
        c = self.corners_xy_m()
        return np.stack([c, np.roll(c, -1, axis=0)], axis=1)
