"""Per-track history: fixed-size ring buffers and the driver window features computed from them.

A buffer keeps the last ``capacity`` samples of one track (time, pose, speed, acceleration, speed
deviation). A silence longer than ``max_gap_s`` restarts the window (no samples are invented over
a gap); a track unheard of for ``timeout_s`` is dropped. When the tracker reports a position
without a speed, the buffer runs :class:`pasmap.tracking.ConstantAccelerationFilter` over the
positions, as the batch pipeline does. Features follow :func:`pasmap.actionlets.window_features`
exactly (linear interpolation of speed and acceleration at ``n_samples`` times over the last
``window_s``), and a track is a sensor only once its whole window lies in the settled part of
its estimate (speed deviation at most ``TrackerConfig.settled_speed_sigma_mps``, as the batch
pipeline's ``valid_step``). The approach summaries of :mod:`pasmap.approach` need the last
:data:`pasmap.approach.HISTORY_S` seconds in the ring.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pasmap.actionlets import WindowSpec
from pasmap.approach import HISTORY_S, MEAN_ACCEL_SPANS_S, RunningPeak, mean_accel_mps2
from pasmap.online.frames import TrackedAgent
from pasmap.tracking import ConstantAccelerationFilter, TrackerConfig, along_track
from pasmap.trajectory import AgentKind, Crosswalk

__all__ = ["TrackBuffer", "TrackBuffers"]

# Columns of a buffer row.
_T, _X, _Y, _H, _V, _A, _S = range(7)


class TrackBuffer:
    """The recent history of one track (a ring buffer of ``capacity`` rows).

    Parameters
    ----------
    capacity : int
        Samples kept.
    tracker : TrackerConfig, optional
        The filter run over positions reported without a speed, and the settling bound.
    """

    def __init__(self, capacity: int, tracker: TrackerConfig | None = None) -> None:
        self._data = np.zeros((capacity, 7))
        self._head = 0  # next row to write
        self._count = 0
        self.tracker = tracker or TrackerConfig()
        self._filter = ConstantAccelerationFilter(self.tracker)
        self._settled_start_s = float("inf")
        self._peak = RunningPeak()
        self.kind = AgentKind.VEHICLE
        self.length_m = 4.5
        self.width_m = 1.8

    def __len__(self) -> int:
        return self._count

    def reset(self) -> None:
        """Forget every sample (a new window, filter and history start with the next one)."""
        self._head = 0
        self._count = 0
        self._filter.reset()
        self._settled_start_s = float("inf")
        self._peak.reset()

    def copy(self) -> TrackBuffer:
        """An independent copy (for updates that must be undone)."""
        # Every attribute is set below: skip the constructor's empty buffer, filter and peak.
        clone = TrackBuffer.__new__(TrackBuffer)
        clone.tracker = self.tracker
        clone._data = self._data.copy()
        clone._head, clone._count = self._head, self._count
        clone._filter = self._filter.copy()
        clone._settled_start_s = self._settled_start_s
        clone._peak = self._peak.copy()
        clone.kind, clone.length_m, clone.width_m = self.kind, self.length_m, self.width_m
        return clone

    @property
    def last_time_s(self) -> float:
        """Time of the newest sample [s] (-inf when empty)."""
        if self._count == 0:
            return float("-inf")
        return float(self._data[(self._head - 1) % self._data.shape[0], _T])

    @property
    def settled_since_s(self) -> float:
        """When the current run of settled estimates began [s] (inf if the newest is not settled)."""
        return self._settled_start_s

    def _last(self) -> NDArray[np.float64]:
        return self._data[(self._head - 1) % self._data.shape[0]]

    def append(self, time_s: float, agent: TrackedAgent, max_gap_s: float) -> None:
        """Add one report.

        Without a speed the position goes through the constant-acceleration filter (its
        position, speed, acceleration and speed deviation are kept); with one, acceleration is
        differentiated from speeds when the tracker gives none, and the tracker's
        ``speed_sigma_mps`` (0 if it gives none: trusted) decides when the track has settled.
        """
        if self._count and time_s - self.last_time_s > max_gap_s:
            self.reset()
        previous = self._last().copy() if self._count else None
        x, y = float(agent.x_m), float(agent.y_m)
        if agent.speed_mps is None:
            state, sigma = self._filter.update(time_s, np.array([x, y]))
            x, y = float(state[0]), float(state[3])
            speed, accel = along_track(state)
            if agent.accel_mps2 is not None:
                accel = float(agent.accel_mps2)
        else:
            speed = float(agent.speed_mps)
            sigma = 0.0 if agent.speed_sigma_mps is None else float(agent.speed_sigma_mps)
            if agent.accel_mps2 is not None:
                accel = float(agent.accel_mps2)
            elif previous is None:
                accel = 0.0  # as pasmap.actionlets.acceleration_mps2: the first sample has none
            else:
                accel = (speed - previous[_V]) / (time_s - previous[_T])
        if not sigma <= self.tracker.settled_speed_sigma_mps:
            self._settled_start_s = float("inf")
        elif self._settled_start_s == float("inf"):
            self._settled_start_s = float(time_s)
        self._peak.update(float(time_s), speed, self._settled_start_s)
        self._data[self._head] = (time_s, x, y, agent.heading_rad, speed, accel, sigma)
        self._head = (self._head + 1) % self._data.shape[0]
        self._count = min(self._count + 1, self._data.shape[0])
        self.kind, self.length_m, self.width_m = agent.kind, float(agent.length_m), float(agent.width_m)

    def samples(self) -> NDArray[np.float64]:
        """The buffered rows, oldest first, shape (n, 7): time, x, y, heading, speed, accel, speed deviation."""
        cap = self._data.shape[0]
        if self._count < cap:
            return self._data[: self._count]
        return np.concatenate([self._data[self._head :], self._data[: self._head]])

    def pose(self) -> tuple[float, float, float]:
        """Newest ``(x_m, y_m, heading_rad)`` (filtered when the buffer runs the filter)."""
        row = self._last()
        return float(row[_X]), float(row[_Y]), float(row[_H])

    def features(self, spec: WindowSpec, crosswalk: Crosswalk, approach: bool = False) -> NDArray[np.float64] | None:
        """Window features at the newest sample, or None while the track is not a sensor yet.

        Shape (1 + 2 n_samples,), or with ``approach`` the approach summaries appended
        (:func:`pasmap.approach.approach_features`; shape (1 + 2 n_samples + 4,)). None until
        the window lies inside the history and inside the settled part of the estimate, or
        (with ``approach``) while the ring does not hold the history the summaries need. The
        same values as :func:`pasmap.actionlets.window_features` and
        :attr:`pasmap.pipeline.EpisodeFrames.approach_features` over the whole track (their
        interpolation only reads the two samples around each query time).
        """
        if self._count < 2:
            return None
        rows = self.samples()
        t = rows[:, _T]
        now = t[-1]
        if not now >= self._settled_start_s + spec.window_s - 1e-9:
            return None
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
        window = np.concatenate([np.asarray(distance, dtype=float).reshape(1), speeds, accels])
        if not approach:
            return window
        start = self._settled_start_s
        if not full_history and t[0] > max(now - HISTORY_S, start):
            return None  # the ring no longer holds the history of the summaries
        speed = float(rows[-1, _V])
        drop, since = self._peak.summaries(float(now), speed)
        mean_accels = [mean_accel_mps2(float(now), start, span, t, rows[:, _V]) for span in MEAN_ACCEL_SPANS_S]
        return np.concatenate([window, [drop, *mean_accels, since]])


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
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        self.tracks: dict[str, TrackBuffer] = {}

    def update(self, time_s: float, agents: tuple[TrackedAgent, ...]) -> None:
        """Append this frame's reports and drop tracks silent for longer than ``timeout_s``."""
        for agent in agents:
            buffer = self.tracks.get(agent.track_id)
            if buffer is None:
                buffer = self.tracks[agent.track_id] = TrackBuffer(self.capacity, self.tracker)
            buffer.append(time_s, agent, self.max_gap_s)
        stale = [tid for tid, b in self.tracks.items() if time_s - b.last_time_s > self.timeout_s]
        for tid in stale:
            del self.tracks[tid]

    def copy(self) -> TrackBuffers:
        """An independent copy (for updates that must be undone)."""
        other = TrackBuffers(self.capacity, self.max_gap_s, self.timeout_s, self.tracker)
        other.tracks = {tid: b.copy() for tid, b in self.tracks.items()}
        return other
