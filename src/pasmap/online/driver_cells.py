"""World-frame estimates read at an observed driver's grid cells, where the batch pipeline scores.

The online mapper keeps its maps in the world frame; the batch pipeline
(:func:`pasmap.pipeline.map_episode`) scores in the observed driver's body frame. These readers
place the driver-frame cell centres at the driver's true pose and take the world cell that
contains each centre (nearest-cell lookup), so that an online estimate is scored on exactly the
batch pipeline's cells, truth and lidar sightings.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from pasmap.geometry import world_from_body_points
from pasmap.lidar import CellState
from pasmap.online.mapper import MapEstimate
from pasmap.online.resample import sample_world
from pasmap.pipeline import EpisodeFrames

__all__ = ["driver_frame_probability", "with_world_cell_states"]


def driver_frame_probability(
    estimates: list[MapEstimate], batch: EpisodeFrames, which: str = "fused"
) -> NDArray[np.float64]:
    """A method's world map read at the observed driver's grid cells, valid steps only.

    Parameters
    ----------
    estimates : list of MapEstimate
        The mapper's estimate at every step of the episode (one per frame).
    batch : EpisodeFrames
        The batch pipeline's frames of the same episode (driver pose, grid, valid steps).
    which : {"fused", "standard"}
        The fused map (people as sensors) or the ego-only standard grid.

    Returns
    -------
    ndarray of float, shape (n_valid_steps, rows, cols)
        Probabilities of occupancy; driver cells outside the world grid read 0.5.
    """
    steps = np.flatnonzero(batch.valid_step)
    centres = batch.geometry.cell_centers_xy_m()
    out = np.empty((steps.size, *batch.geometry.shape))
    for k, step in enumerate(steps):
        x, y, h = batch.driver_pose[step]
        points = world_from_body_points(centres, x, y, h)
        estimate = estimates[step]
        values = estimate.probability if which == "fused" else estimate.standard
        out[k] = sample_world(values, estimate.geometry, points, fill=0.5)
    return out


def with_world_cell_states(estimates: list[MapEstimate], batch: EpisodeFrames) -> EpisodeFrames:
    """``batch`` with its cell states replaced by the mapper's world cell states at the driver's cells.

    Pedestrian cells are then the cells the *mapper* counts as hidden (nearest world cell to each
    driver-frame cell centre), the same for every method; the truth, the vehicle cells and the
    lidar sightings stay the batch pipeline's. Without this a driver cell hidden in the batch scan
    could read a world cell the ego sees (a return at 0.9), which is not driver evidence.

    Parameters
    ----------
    estimates : list of MapEstimate
        The mapper's estimate at every step of the episode.
    batch : EpisodeFrames
        The batch pipeline's frames of the same episode.

    Returns
    -------
    EpisodeFrames
        A copy of ``batch``; cell states of the valid steps come from the world map, cells
        outside the world grid are unknown.
    """
    centres = batch.geometry.cell_centers_xy_m()
    states = batch.cell_states.copy()
    for step in np.flatnonzero(batch.valid_step):
        x, y, h = batch.driver_pose[step]
        points = world_from_body_points(centres, x, y, h)
        estimate = estimates[step]
        states[step] = sample_world(
            estimate.cell_states.astype(float), estimate.geometry, points, fill=float(CellState.UNKNOWN)
        )
    return replace(batch, cell_states=states)
