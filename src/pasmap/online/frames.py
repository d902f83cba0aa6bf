"""What a vehicle has at one instant: a lidar sweep, its own pose, and its tracker's agents.

:class:`SensorFrame` and :class:`TrackedAgent` carry measurements only (nothing here is ground
truth). :func:`check_frame` validates a whole frame before a mapper changes any state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.errors import PasmapError
from pasmap.trajectory import AgentKind, Crosswalk

__all__ = ["SensorFrame", "TrackedAgent", "check_frame"]


def _agent_kind(kind: object) -> AgentKind:
    if isinstance(kind, AgentKind):
        return kind
    if isinstance(kind, str) and kind.upper() in AgentKind.__members__:
        return AgentKind[kind.upper()]
    names = ", ".join(k.name.lower() for k in AgentKind)
    raise PasmapError(f"unknown agent kind {kind!r} (expected one of: {names})")


@dataclass(frozen=True)
class TrackedAgent:
    """One agent as the ego's tracker reports it (noise included).

    Attributes
    ----------
    track_id : str
        The tracker's identity, stable while the track lives.
    kind : AgentKind
        Vehicle or pedestrian (a name such as ``"vehicle"`` is accepted and converted).
    x_m, y_m, heading_rad : float
        Estimated pose in the world frame [m, m, rad].
    length_m, width_m : float
        Estimated footprint [m].
    speed_mps : float or None
        The tracker's speed estimate [m/s]; None lets the mapper run the constant-acceleration
        filter of :mod:`pasmap.tracking` over the reported positions (as the batch pipeline
        does).
    accel_mps2 : float or None
        The tracker's acceleration along the direction of travel [m/s^2]; None lets the mapper
        differentiate speeds (backward differences) when a speed is given.
    speed_sigma_mps : float or None
        Standard deviation of the tracker's speed estimate [m/s]: the track is used as a sensor
        only once it is at most ``TrackerConfig.settled_speed_sigma_mps`` for a whole window.
        None with a speed means the speed is trusted as given.
    """

    track_id: str
    kind: AgentKind
    x_m: float
    y_m: float
    heading_rad: float
    length_m: float = 4.5
    width_m: float = 1.8
    speed_mps: float | None = None
    accel_mps2: float | None = None
    speed_sigma_mps: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", _agent_kind(self.kind))
        object.__setattr__(self, "track_id", str(self.track_id))


@dataclass(frozen=True)
class SensorFrame:
    """Everything the mapper reads at one time step.

    Attributes
    ----------
    time_s : float
        Time stamp [s]; must increase from frame to frame.
    ego_x_m, ego_y_m, ego_heading_rad : float
        Ego (and lidar) pose in the world frame.
    ranges_m : ndarray of shape (n_beams,)
        Measured range per beam [m], beam ``k`` at ``ego_heading_rad - pi + k 2 pi / n_beams``;
        ``inf`` means no return within the lidar's range.
    agents : tuple of TrackedAgent
        The tracker's agents (not the ego).
    crosswalk : Crosswalk or None
        Map context for the driver features (the nearest crossing); None falls back on
        :attr:`pasmap.online.MapperConfig.crosswalk`.
    """

    time_s: float
    ego_x_m: float
    ego_y_m: float
    ego_heading_rad: float
    ranges_m: NDArray[np.float64]
    agents: tuple[TrackedAgent, ...] = ()
    crosswalk: Crosswalk | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "ranges_m", np.asarray(self.ranges_m, dtype=float))
        object.__setattr__(self, "agents", tuple(self.agents))


def _finite(value: object) -> bool:
    try:
        return math.isfinite(float(value))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False


def check_frame(frame: SensorFrame, n_beams: int, last_time_s: float | None) -> None:
    """Raise :class:`PasmapError` naming the first problem of ``frame``; change nothing.

    Checks the time stamp (finite, after ``last_time_s``), the ego pose (finite), the ranges
    (one per beam, none NaN or negative) and every agent (known kind, finite pose and size,
    finite speed and acceleration where given, ids unique within the frame).
    """
    if not isinstance(frame, SensorFrame):
        raise PasmapError(f"expected a SensorFrame, got {type(frame).__name__}")
    if not _finite(frame.time_s):
        raise PasmapError(f"frame time {frame.time_s!r} is not a finite number")
    if last_time_s is not None and not frame.time_s > last_time_s:
        raise PasmapError(
            f"frame time {frame.time_s} s does not come after the previous frame's {last_time_s} s "
            "(time going backwards or repeated)"
        )
    for name in ("ego_x_m", "ego_y_m", "ego_heading_rad"):
        if not _finite(getattr(frame, name)):
            raise PasmapError(f"frame at {frame.time_s} s: ego pose {name} is {getattr(frame, name)!r}")
    ranges = frame.ranges_m
    if ranges.shape != (n_beams,):
        raise PasmapError(f"frame at {frame.time_s} s: {ranges.shape} ranges, the lidar has {n_beams} beams")
    if not (ranges >= 0).all():  # NaN or negative: one pass, then which
        if np.isnan(ranges).any():
            raise PasmapError(
                f"frame at {frame.time_s} s: {int(np.isnan(ranges).sum())} ranges are NaN (use inf for no return)"
            )
        raise PasmapError(f"frame at {frame.time_s} s: negative ranges")
    seen: set[str] = set()
    for agent in frame.agents:
        if not isinstance(agent, TrackedAgent):
            raise PasmapError(f"frame at {frame.time_s} s: agents must be TrackedAgent, got {type(agent).__name__}")
        _agent_kind(agent.kind)
        for name in ("x_m", "y_m", "heading_rad", "length_m", "width_m"):
            if not _finite(getattr(agent, name)):
                raise PasmapError(
                    f"frame at {frame.time_s} s: track {agent.track_id} has {name} = {getattr(agent, name)!r}"
                )
        if not (agent.length_m > 0 and agent.width_m > 0):
            raise PasmapError(f"frame at {frame.time_s} s: track {agent.track_id} has a non-positive size")
        for name in ("speed_mps", "accel_mps2"):
            value = getattr(agent, name)
            if value is not None and not _finite(value):
                raise PasmapError(f"frame at {frame.time_s} s: track {agent.track_id} has {name} = {value!r}")
        sigma = agent.speed_sigma_mps
        if sigma is not None and not (isinstance(sigma, int | float) and sigma >= 0):  # inf: not settled
            raise PasmapError(f"frame at {frame.time_s} s: track {agent.track_id} has speed_sigma_mps = {sigma!r}")
        if agent.track_id in seen:
            raise PasmapError(f"frame at {frame.time_s} s: track id {agent.track_id} appears twice")
        seen.add(agent.track_id)
