"""What a replay shows at each step, as plain data (no file format here).

The experiment that runs a replay fills these; the writers in :mod:`pasmap.export` turn them
into an MCAP file or an animation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.geometry import Rectangle
from pasmap.grid import GridGeometry

__all__ = ["Box", "ReplayStep"]


@dataclass(frozen=True)
class Box:
    """An oriented box to draw: id, centre [m], heading [rad], length and width [m], what it is."""

    box_id: str
    x_m: float
    y_m: float
    heading_rad: float
    length_m: float
    width_m: float
    kind: str  # "ego", "vehicle", "pedestrian_truth", "static", "stop_point", "risk_cell"

    @classmethod
    def from_rectangle(cls, box_id: str, rect: Rectangle, kind: str = "static") -> Box:
        """A box for a static :class:`pasmap.geometry.Rectangle`."""
        return cls(box_id, rect.center_x_m, rect.center_y_m, rect.heading_rad, rect.length_m, rect.width_m, kind)


@dataclass(frozen=True)
class ReplayStep:
    """One step of a replay.

    Attributes
    ----------
    time_s : float
    ego : Box
    geometry : GridGeometry
        World-aligned grid of both maps.
    standard : ndarray of shape geometry.shape
        Ego-only standard grid (probability).
    fused : ndarray of shape geometry.shape
        Fused map (probability).
    boxes : tuple of Box
        Tracked agents, ground-truth pedestrians, static obstacles (closed-loop replays add the
        planned stop point and the risk cells).
    texts : tuple of str
        Lines shown with the step (closed-loop replays: the ego's speed and plan).
    """

    time_s: float
    ego: Box
    geometry: GridGeometry
    standard: NDArray[np.float64]
    fused: NDArray[np.float64]
    boxes: tuple[Box, ...]
    texts: tuple[str, ...] = ()
