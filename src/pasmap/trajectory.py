"""Time-indexed agent states: the one episode format that both ``sim`` and ``datasets`` emit.

An :class:`Episode` is what the mapping pipeline consumes: the *observed* driver (whose actions are
the people-as-sensors measurement), an ego vehicle (simulated or placed virtually), the other
agents (pedestrians, vehicles), static obstacles and the crosswalk.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from pasmap.geometry import Rectangle

__all__ = ["AgentKind", "Crosswalk", "Episode", "Track"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class AgentKind(IntEnum):
    """What an agent is; decides how it blocks lidar beams and fills ground truth."""

    VEHICLE = 0
    PEDESTRIAN = 1


@dataclass(frozen=True)
class Track:
    """States of one agent on the episode's time base.

    Attributes
    ----------
    agent_id : str
        Identifier, unique within the episode.
    kind : AgentKind
        Vehicle (an oriented ``length_m`` x ``width_m`` rectangle) or pedestrian (a disc of
        diameter ``width_m``).
    xy_m : ndarray of shape (T, 2)
        Centre position [m]; undefined (may hold anything finite) where ``present`` is False.
    heading_rad : ndarray of shape (T,)
        Heading [rad].
    speed_mps : ndarray of shape (T,)
        Longitudinal speed [m/s].
    present : ndarray of shape (T,), bool
        Whether the agent exists in the scene at each time step.
    length_m, width_m : float
        Footprint [m].
    """

    agent_id: str
    kind: AgentKind
    xy_m: FloatArray
    heading_rad: FloatArray
    speed_mps: FloatArray
    present: BoolArray
    length_m: float
    width_m: float

    def __post_init__(self) -> None:
        n = self.xy_m.shape[0]
        if self.xy_m.ndim != 2 or self.xy_m.shape[1] != 2:
            raise ValueError(f"track {self.agent_id}: xy_m must have shape (T, 2), got {self.xy_m.shape}")
        for name in ("heading_rad", "speed_mps", "present"):
            if getattr(self, name).shape != (n,):
                raise ValueError(
                    f"track {self.agent_id}: {name} must have shape ({n},), got {getattr(self, name).shape}"
                )
        if not (self.length_m > 0 and self.width_m > 0):
            raise ValueError(f"track {self.agent_id}: footprint must be positive")

    @property
    def n_steps(self) -> int:
        """Number of time steps T."""
        return int(self.xy_m.shape[0])

    def footprint(self, step: int) -> Rectangle:
        """The vehicle rectangle at ``step`` (for pedestrians, the bounding square of the disc)."""
        return Rectangle(
            float(self.xy_m[step, 0]),
            float(self.xy_m[step, 1]),
            self.length_m,
            self.width_m,
            float(self.heading_rad[step]),
        )


@dataclass(frozen=True)
class Crosswalk:
    """A crossing band: a centre line with a width.

    Attributes
    ----------
    center_xy_m : tuple of float
        A point on the band's centre line [m].
    line_heading_rad : float
        Direction of the centre line (the direction pedestrians walk) [rad].
    width_m : float
        Width of the band, measured across the centre line [m].
    """

    center_xy_m: tuple[float, float]
    line_heading_rad: float
    width_m: float

    def signed_distance_m(self, xy_m: FloatArray, heading_rad: FloatArray) -> FloatArray:
        """Distance from ``xy_m`` to the centre line along the direction of travel.

        Positive while the centre line is still ahead of a vehicle heading ``heading_rad``,
        negative once it has passed. Shapes broadcast: ``xy_m`` (..., 2), ``heading_rad`` (...).
        """
        normal = np.array([-np.sin(self.line_heading_rad), np.cos(self.line_heading_rad)])
        offset = np.asarray(self.center_xy_m) - np.asarray(xy_m)
        along_normal = offset @ normal
        travel_dot_normal = np.cos(heading_rad) * normal[0] + np.sin(heading_rad) * normal[1]
        orientation = np.where(travel_dot_normal >= 0, 1.0, -1.0)
        return along_normal * orientation


@dataclass(frozen=True)
class Episode:
    """One interaction: an observed driver, an ego, other agents and the static scene.

    Attributes
    ----------
    episode_id : str
        Unique identifier (trial number, clip and vehicle id, ...).
    time_s : ndarray of shape (T,)
        Time stamps [s], strictly increasing.
    observed : Track
        The human-driven vehicle whose behaviour is the measurement.
    ego : Track or None
        The ego vehicle carrying the lidar; None when a virtual ego is placed later.
    others : tuple of Track
        Pedestrians and other vehicles.
    static_obstacles : tuple of Rectangle
        Occluders that never move (bus stop, parked cars given as static).
    crosswalk : Crosswalk
        The crossing the observed driver approaches.
    group : str
        Grouping key for honest splits (subject in the simulator, session or clip in real data).
    labels : dict of str to str
        Descriptive labels (pedestrian behaviour, source), never used by the method.
    """

    episode_id: str
    time_s: FloatArray
    observed: Track
    ego: Track | None
    others: tuple[Track, ...]
    static_obstacles: tuple[Rectangle, ...]
    crosswalk: Crosswalk
    group: str
    labels: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.time_s.shape[0]
        if self.time_s.ndim != 1 or n < 2 or np.any(np.diff(self.time_s) <= 0):
            raise ValueError(f"episode {self.episode_id}: time_s must be strictly increasing, length >= 2")
        tracks = [self.observed, *self.others] + ([self.ego] if self.ego is not None else [])
        for track in tracks:
            if track.n_steps != n:
                raise ValueError(
                    f"episode {self.episode_id}: track {track.agent_id} has {track.n_steps} steps, time base has {n}"
                )

    @property
    def n_steps(self) -> int:
        """Number of time steps T."""
        return int(self.time_s.shape[0])

    @property
    def pedestrians(self) -> tuple[Track, ...]:
        """The pedestrian tracks among ``others``."""
        return tuple(t for t in self.others if t.kind == AgentKind.PEDESTRIAN)
