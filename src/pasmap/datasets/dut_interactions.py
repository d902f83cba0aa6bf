"""DUT clips -> observed-driver :class:`~pasmap.trajectory.Episode` records (Case 1 on real data).

Protocol (``docs/protocols.md``, "Case 1 on real data"): every moving vehicle that starts on the
approach side of the crossing band and crosses its centre line is an observed driver. Its episode
runs from its first frame (the first ``history_s`` are feature history; t = 0 is the first frame
with a full window) to T, the first frame where the car's centre passes the band's far edge, or its
heading has turned more than ``max_turn_deg`` since it crossed the centre line, or its track ends.
All other vehicles (the parked cars included) and all pedestrians of the clip travel along in
``others`` with ``present`` masks. The ego carrying the lidar is virtual: it follows the observed
car's own path ``ego_behind_m`` behind it, optionally shifted ``ego_left_m`` to the driver's left.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.datasets.dut import REAL_LEFT_SIGN, DutClip, DutTrack, session_of
from pasmap.geometry import body_from_world_points, wrap_angle
from pasmap.trajectory import AgentKind, Crosswalk, Episode, Track

__all__ = [
    "DutInteractionConfig",
    "ObservedDriver",
    "find_observed_drivers",
    "interactions_from_dut",
    "virtual_ego_track",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DutInteractionConfig:
    """How DUT clips become episodes.

    Attributes
    ----------
    history_s : float
        Feature history before t = 0 [s] (the actionlet window).
    max_turn_deg : float
        The episode ends once the heading differs this much from the heading at the centre-line
        crossing [deg]. Measured from the crossing, not from t = 0, because cars turning in from
        the east-west road would otherwise end before they reach the crossing.
    vehicle_length_m, vehicle_width_m : float
        Car footprint [m] (DUT gives no sizes).
    pedestrian_diameter_m : float
        Pedestrian disc that blocks lidar rays [m].
    ego_behind_m : float
        Distance behind the observed car along its path where the virtual ego sits [m].
    ego_left_m : float
        Lateral shift of the ego to the observed driver's real left [m] (0 = same lane).
    group_by : {"clip", "session"}
        What :attr:`Episode.group` holds; both are always in ``labels``.
    """

    history_s: float = 0.5
    max_turn_deg: float = 45.0
    vehicle_length_m: float = 4.5
    vehicle_width_m: float = 1.8
    pedestrian_diameter_m: float = 0.3
    ego_behind_m: float = 10.0
    ego_left_m: float = 0.0
    group_by: str = "clip"

    def __post_init__(self) -> None:
        for name in ("history_s", "max_turn_deg", "vehicle_length_m", "vehicle_width_m", "pedestrian_diameter_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DutInteractionConfig.{name} must be positive, got {getattr(self, name)}")
        if self.ego_behind_m < 0:
            raise ValueError("DutInteractionConfig.ego_behind_m must be >= 0")
        if self.group_by not in ("clip", "session"):
            raise ValueError(f"DutInteractionConfig.group_by must be 'clip' or 'session', got {self.group_by!r}")


@dataclass(frozen=True)
class ObservedDriver:
    """An observed-driver interaction found in a clip (indices into the vehicle's samples).

    Attributes
    ----------
    vehicle : DutTrack
        The observed car.
    t0_index : int
        First sample with a full feature history (t = 0).
    crossing_index : int
        First sample on the far side of the centre line.
    end_index : int
        T (inclusive).
    """

    vehicle: DutTrack
    t0_index: int
    crossing_index: int
    end_index: int


def _side_m(xy_m: FloatArray, crosswalk: Crosswalk) -> FloatArray:
    normal = np.array([-np.sin(crosswalk.line_heading_rad), np.cos(crosswalk.line_heading_rad)])
    return (np.asarray(xy_m) - np.asarray(crosswalk.center_xy_m)) @ normal


def find_observed_drivers(
    clip: DutClip, crosswalk: Crosswalk, config: DutInteractionConfig | None = None
) -> list[ObservedDriver]:
    """Moving vehicles of ``clip`` that start on the approach side and cross the centre line.

    Parameters
    ----------
    clip : DutClip
    crosswalk : Crosswalk
        The band, in the clip's common frame.
    config : DutInteractionConfig, optional

    Returns
    -------
    list of ObservedDriver
        In vehicle-id order.
    """
    cfg = config or DutInteractionConfig()
    history = int(np.ceil(cfg.history_s * clip.fps - 1e-9))
    half = crosswalk.width_m / 2.0
    found = []
    for vehicle in clip.vehicles:
        if vehicle.is_parked:
            continue
        side = _side_m(vehicle.xy_m, crosswalk)
        start = np.sign(side[0])
        if abs(side[0]) <= half:
            continue  # starts inside the band: no approach
        crossed = np.flatnonzero(np.sign(side) != start)
        if crossed.size == 0:
            continue
        k_cross = int(crossed[0])
        heading_at_cross = vehicle.heading_rad[k_cross]
        after = np.arange(k_cross, side.shape[0])
        beyond = -start * side[after] > half
        turned = np.abs(wrap_angle(vehicle.heading_rad[after] - heading_at_cross)) > np.radians(cfg.max_turn_deg)
        stop = np.flatnonzero(beyond | turned)
        end = int(after[stop[0]]) if stop.size else side.shape[0] - 1
        if end <= history:
            continue
        found.append(ObservedDriver(vehicle, history, k_cross, end))
    return found


def virtual_ego_track(observed: Track, behind_m: float, left_m: float = 0.0, agent_id: str = "ego") -> Track:
    """A virtual ego that follows ``observed`` along its own path.

    At each step the ego sits ``behind_m`` of arc length behind the observed car on the path the
    car has driven so far (before the first sample the path is extended straight back along the
    first heading), heading along the path, then shifted ``left_m`` to the driver's real left
    (body y times :data:`~pasmap.datasets.dut.REAL_LEFT_SIGN` in the mirrored DUT frame).

    Parameters
    ----------
    observed : Track
        The observed car, present at every step.
    behind_m : float
        Arc length behind the car [m].
    left_m : float
        Shift to the real left [m].
    agent_id : str

    Returns
    -------
    Track
        Same time base, footprint and speed as ``observed``.
    """
    xy = observed.xy_m
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    heading = np.unwrap(observed.heading_rad)
    target = arc - behind_m
    ego_xy = np.stack([np.interp(target, arc, xy[:, 0]), np.interp(target, arc, xy[:, 1])], axis=1)
    ego_heading = np.interp(target, arc, heading)
    before = target < 0
    if np.any(before):
        h0 = heading[0]
        ego_xy[before] = xy[0] + target[before, None] * np.array([np.cos(h0), np.sin(h0)])
        ego_heading[before] = h0
    if left_m:
        lateral = REAL_LEFT_SIGN * left_m
        ego_xy = ego_xy + lateral * np.stack([-np.sin(ego_heading), np.cos(ego_heading)], axis=1)
    return Track(
        agent_id=agent_id,
        kind=AgentKind.VEHICLE,
        xy_m=ego_xy,
        heading_rad=wrap_angle(ego_heading),
        speed_mps=observed.speed_mps.copy(),
        present=np.ones(observed.n_steps, dtype=bool),
        length_m=observed.length_m,
        width_m=observed.width_m,
    )


def _resample(track: DutTrack, frames: NDArray[np.int64], agent_id: str, length_m: float, width_m: float) -> Track:
    """``track`` on the episode's frames; absent frames hold the nearest sample (finite filler)."""
    idx = np.searchsorted(track.frame, frames)
    idx_clipped = np.clip(idx, 0, track.frame.shape[0] - 1)
    present = track.frame[idx_clipped] == frames
    nearest = np.clip(np.searchsorted(track.frame, frames, side="left"), 0, track.frame.shape[0] - 1)
    return Track(
        agent_id=agent_id,
        kind=track.kind,
        xy_m=track.xy_m[nearest].copy(),
        heading_rad=track.heading_rad[nearest].copy(),
        speed_mps=np.where(present, track.speed_mps[nearest], 0.0),
        present=present,
        length_m=length_m,
        width_m=width_m,
    )


def _hide_where_ego_inside(track: Track, ego: Track) -> Track:
    """A real car that the virtual ego overlaps is the ego's own body at those steps: drop it."""
    body = body_from_world_points(ego.xy_m, track.xy_m[:, 0], track.xy_m[:, 1], track.heading_rad)
    inside = (np.abs(body[:, 0]) <= track.length_m / 2) & (np.abs(body[:, 1]) <= track.width_m / 2)
    if not np.any(inside & track.present):
        return track
    return Track(
        track.agent_id, track.kind, track.xy_m, track.heading_rad, track.speed_mps,
        track.present & ~inside, track.length_m, track.width_m,
    )  # fmt: skip


def interactions_from_dut(
    clips: Sequence[DutClip], crosswalk: Crosswalk, config: DutInteractionConfig | None = None
) -> list[Episode]:
    """Build one observed-driver episode per interaction in ``clips``.

    Parameters
    ----------
    clips : sequence of DutClip
        Crosswalk clips in one common frame.
    crosswalk : Crosswalk
        The band (e.g. from :func:`pasmap.datasets.dut.infer_dut_crosswalk`).
    config : DutInteractionConfig, optional

    Returns
    -------
    list of Episode
        ``episode_id`` is ``"<clip>/veh<id>"``; ``labels`` hold ``clip``, ``session``,
        ``vehicle_id``, ``t0_step``, ``crossing_step`` and ``source``; ``group`` is the clip or
        the session (``config.group_by``).
    """
    cfg = config or DutInteractionConfig()
    episodes = []
    for clip in clips:
        session = session_of(clip)
        for found in find_observed_drivers(clip, crosswalk, cfg):
            vehicle = found.vehicle
            n = found.end_index + 1
            frames = vehicle.frame[:n]
            observed = Track(
                agent_id=f"veh{vehicle.track_id}",
                kind=AgentKind.VEHICLE,
                xy_m=vehicle.xy_m[:n].copy(),
                heading_rad=vehicle.heading_rad[:n].copy(),
                speed_mps=vehicle.speed_mps[:n].copy(),
                present=np.ones(n, dtype=bool),
                length_m=cfg.vehicle_length_m,
                width_m=cfg.vehicle_width_m,
            )
            ego = virtual_ego_track(observed, cfg.ego_behind_m, cfg.ego_left_m)
            others: list[Track] = []
            for other in clip.vehicles:
                if other.track_id == vehicle.track_id or other.frame[-1] < frames[0] or other.frame[0] > frames[-1]:
                    continue
                track = _resample(other, frames, f"veh{other.track_id}", cfg.vehicle_length_m, cfg.vehicle_width_m)
                track = _hide_where_ego_inside(track, ego)
                if track.present.any():
                    others.append(track)
            for ped in clip.pedestrians:
                if ped.frame[-1] < frames[0] or ped.frame[0] > frames[-1]:
                    continue
                d = cfg.pedestrian_diameter_m
                track = _resample(ped, frames, f"ped{ped.track_id}", d, d)
                if track.present.any():
                    others.append(track)
            episodes.append(
                Episode(
                    episode_id=f"{clip.name}/veh{vehicle.track_id}",
                    time_s=clip.time_s(frames),
                    observed=observed,
                    ego=ego,
                    others=tuple(others),
                    static_obstacles=(),
                    crosswalk=crosswalk,
                    group=clip.name if cfg.group_by == "clip" else session,
                    labels={
                        "source": "dut",
                        "clip": clip.name,
                        "session": session,
                        "vehicle_id": str(vehicle.track_id),
                        "t0_step": str(found.t0_index),
                        "crossing_step": str(found.crossing_index),
                    },
                )
            )
    return episodes
