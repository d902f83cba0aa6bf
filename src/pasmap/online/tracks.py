"""Per-track history: fixed-size ring buffers and the driver window features computed from them.

A buffer keeps the last ``capacity`` samples of one track (time, pose, speed, acceleration). A
silence longer than ``max_gap_s`` restarts the window (no samples are invented over a gap); a
track unheard of for ``timeout_s`` is dropped. Features follow
:func:`pasmap.actionlets.window_features` exactly: linear interpolation of speed and acceleration
at ``n_samples`` times over the last ``window_s``, valid once the window lies inside the history.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.actionlets import WindowSpec
from pasmap.online.frames import TrackedAgent
from pasmap.trajectory import AgentKind, Crosswalk

__all__ = ["TrackBuffer", "TrackBuffers"]

# Columns of a buffer row.
_T, _X, _Y, _H, _V, _A = range(6)


class TrackBuffer:
    """The recent history of one track (a ring buffer of ``capacity`` rows).

    Parameters
    ----------
    capacity : int
        Samples kept.
    """

    def __init__(self, capacity: int) -> None:
        self._data = np.zeros((capacity, 6))
        self._head = 0  # next row to write
        self._count = 0
        self.kind = AgentKind.VEHICLE
        self.length_m = 4.5
        self.width_m = 1.8

    def __len__(self) -> int:
        return self._count

    def reset(self) -> None:
        """Forget every sample (a new window starts with the next one)."""
        self._head = 0
        self._count = 0

    @property
    def last_time_s(self) -> float:
        """Time of the newest sample [s] (-inf when empty)."""
        if self._count == 0:
            return float("-inf")
        return float(self._data[(self._head - 1) % self._data.shape[0], _T])

    def _last(self) -> NDArray[np.float64]:
        return self._data[(self._head - 1) % self._data.shape[0]]

    def append(self, time_s: float, agent: TrackedAgent, max_gap_s: float) -> None:
        """Add one report; speed and acceleration are differentiated when the tracker gives none."""
        if self._count and time_s - self.last_time_s > max_gap_s:
            self.reset()
        previous = self._last().copy() if self._count else None
        if agent.speed_mps is not None:
            speed = float(agent.speed_mps)
        elif previous is None:
            speed = 0.0
        else:
            dt = time_s - previous[_T]
            step = np.array([agent.x_m - previous[_X], agent.y_m - previous[_Y]])
            heading = np.array([np.cos(agent.heading_rad), np.sin(agent.heading_rad)])
            speed = float(step @ heading / dt)
        if agent.accel_mps2 is not None:
            accel = float(agent.accel_mps2)
        elif previous is None:
            accel = 0.0  # as pasmap.actionlets.acceleration_mps2: the first sample has none
        else:
            accel = (speed - previous[_V]) / (time_s - previous[_T])
        self._data[self._head] = (time_s, agent.x_m, agent.y_m, agent.heading_rad, speed, accel)
        self._head = (self._head + 1) % self._data.shape[0]
        self._count = min(self._count + 1, self._data.shape[0])
        self.kind, self.length_m, self.width_m = agent.kind, float(agent.length_m), float(agent.width_m)

    def samples(self) -> NDArray[np.float64]:
        """The buffered rows, oldest first, shape (n, 6): time, x, y, heading, speed, accel."""
        cap = self._data.shape[0]
        if self._count < cap:
            return self._data[: self._count]
        return np.concatenate([self._data[self._head :], self._data[: self._head]])

    def pose(self) -> tuple[float, float, float]:
        """Newest ``(x_m, y_m, heading_rad)``."""
        row = self._last()
        return float(row[_X]), float(row[_Y]), float(row[_H])

    def features(self, spec: WindowSpec, crosswalk: Crosswalk) -> NDArray[np.float64] | None:
        """Window features at the newest sample, shape (1 + 2 n_samples,), or None if the window is not full.

        The same values as :func:`pasmap.actionlets.window_features` over the whole track (its
        interpolation only reads the two samples around each query time).
        """
        if self._count < 2:
            return None
        rows = self.samples()
        t = rows[:, _T]
        now = t[-1]
        full_history = self._count < self._data.shape[0]
        if full_history:
            if not now >= t[0] + spec.window_s - 1e-9:
                return None
        elif t[0] > now - spec.window_s:
            return None  # the ring has overwritten part of the window
        sample_t = now + _offsets(spec)
        speeds = np.interp(sample_t, t, rows[:, _V])
        accels = np.interp(sample_t, t, rows[:, _A])
        distance = crosswalk.signed_distance_m(rows[-1:, _X:_H], rows[-1:, _H])
        return np.concatenate([np.asarray(distance, dtype=float).reshape(1), speeds, accels])


_OFFSETS: dict[tuple[float, int], NDArray[np.float64]] = {}


def _offsets(spec: WindowSpec) -> NDArray[np.float64]:
    key = (spec.window_s, spec.n_samples)
    if key not in _OFFSETS:
        _OFFSETS[key] = np.linspace(-spec.window_s, 0.0, spec.n_samples)
    return _OFFSETS[key]


@dataclass
class TrackBuffers:
    """All live tracks by id."""

    capacity: int
    max_gap_s: float
    timeout_s: float

    def __post_init__(self) -> None:
        self.tracks: dict[str, TrackBuffer] = {}

    def update(self, time_s: float, agents: tuple[TrackedAgent, ...]) -> None:
        """Append this frame's reports and drop tracks silent for longer than ``timeout_s``."""
        for agent in agents:
            buffer = self.tracks.get(agent.track_id)
            if buffer is None:
                buffer = self.tracks[agent.track_id] = TrackBuffer(self.capacity)
            buffer.append(time_s, agent, self.max_gap_s)
        stale = [tid for tid, b in self.tracks.items() if time_s - b.last_time_s > self.timeout_s]
        for tid in stale:
            del self.tracks[tid]

    def copy(self) -> TrackBuffers:
        """An independent copy (for updates that must be undone)."""
        other = TrackBuffers(self.capacity, self.max_gap_s, self.timeout_s)
        for tid, b in self.tracks.items():
            clone = TrackBuffer(self.capacity)
            clone._data = b._data.copy()
            clone._head, clone._count = b._head, b._count
            clone.kind, clone.length_m, clone.width_m = b.kind, b.length_m, b.width_m
            other.tracks[tid] = clone
        return other
