"""The one adapter from an episode (simulated or recorded) to the frames a vehicle would have.

For each step: the ego's lidar ray-cast against the static obstacles, the vehicles and the
pedestrians (ranges per beam, ``inf`` without a return), the ego pose, and the tracker's report
of every other vehicle. With a :class:`pasmap.tracking.TrackerConfig` the reported positions,
speeds and accelerations come from the constant-acceleration Kalman filter over noisy
positions, drawn exactly as :func:`pasmap.pipeline.map_episode` draws them for the observed car
(same generator), so online and batch see the same tracked inputs, with the filter's speed
deviation (the mapper uses a track once it has settled). With ``positions_only`` the tracker
reports the noisy positions alone and the mapper runs the filter itself. Without a tracker,
the tracks are reported as recorded (speed given, acceleration left to the mapper). Pedestrians are not
reported as tracks: they are not sensors, and the lidar already sees the ones that are visible.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.errors import PasmapError
from pasmap.lidar import Lidar
from pasmap.online.frames import SensorFrame, TrackedAgent
from pasmap.raycast import cast_rays, segments_from_rectangles
from pasmap.trajectory import AgentKind, Episode, Track

__all__ = ["frames_from_episode", "tracked_states"]


_Reports = tuple[
    NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None, NDArray[np.float64] | None
]


def tracked_states(episode: Episode, track: Track, tracker: Any, positions_only: bool = False) -> _Reports:
    """What the ego's tracker reports of ``track`` at every step: xy (T, 2), speed, acceleration and speed deviation (T,).

    ``tracker`` is a :class:`pasmap.tracking.TrackerConfig` or None (the recorded track, speed
    as recorded, acceleration and deviation None). With ``positions_only`` the noisy
    measurements alone (speed, acceleration and deviation None). Steps where the track is
    absent hold NaN.
    """
    if tracker is None:
        return track.xy_m.astype(float), track.speed_mps.astype(float), None, None
    from pasmap.tracking import estimate_track, measure_positions, track_rng

    key = episode.episode_id if track is episode.observed else f"{episode.episode_id}/{track.agent_id}"
    measured = measure_positions(track.xy_m, tracker, track_rng(tracker, key))
    if positions_only:
        return np.where(track.present[:, None], measured, np.nan), None, None, None
    xy = np.full((episode.n_steps, 2), np.nan)
    speed = np.full(episode.n_steps, np.nan)
    accel = np.full(episode.n_steps, np.nan)
    sigma = np.full(episode.n_steps, np.nan)
    present = track.present
    edges = np.flatnonzero(np.diff(np.concatenate([[False], present, [False]]).astype(int)))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start < 2:
            continue  # a single sighting gives no motion estimate
        est = estimate_track(episode.time_s[start:stop], measured[start:stop], tracker)
        xy[start:stop], speed[start:stop], accel[start:stop] = est.xy_m, est.speed_mps, est.accel_mps2
        sigma[start:stop] = est.speed_sigma_mps
    return xy, speed, accel, sigma


def frames_from_episode(
    episode: Episode, lidar: Lidar | None = None, tracker: Any = None, positions_only: bool = False
) -> Iterator[SensorFrame]:
    """Render the :class:`SensorFrame` of every step of ``episode``.

    Parameters
    ----------
    episode : Episode
        Needs an ego track (real-data episodes: place a virtual ego first).
    lidar : Lidar, optional
        The ego's lidar (default :class:`pasmap.lidar.Lidar`).
    tracker : pasmap.tracking.TrackerConfig, optional
        How the ego's tracker perceives the other vehicles (None: as recorded).
    positions_only : bool
        With a tracker: report the noisy positions without speed or acceleration (the mapper
        filters them).

    Yields
    ------
    SensorFrame
    """
    if episode.ego is None:
        raise PasmapError(f"episode {episode.episode_id}: needs an ego track to carry the lidar")
    lidar = lidar or Lidar()
    ego = episode.ego
    vehicles = [episode.observed] + [t for t in episode.others if t.kind == AgentKind.VEHICLE]
    pedestrians = [t for t in episode.others if t.kind == AgentKind.PEDESTRIAN]
    reports = [tracked_states(episode, v, tracker, positions_only) for v in vehicles]
    static_corners = np.array([r.corners_xy_m() for r in episode.static_obstacles]).reshape(-1, 4, 2)
    static_seg = segments_from_rectangles(static_corners)
    angles = lidar.angles_rad()
    for step in range(episode.n_steps):
        corners = [v.footprint(step).corners_xy_m() for v in vehicles if v.present[step]]
        seg = np.concatenate([static_seg, segments_from_rectangles(np.array(corners).reshape(-1, 4, 2))])
        discs = np.array(
            [[p.xy_m[step, 0], p.xy_m[step, 1], p.width_m / 2.0] for p in pedestrians if p.present[step]]
        ).reshape(-1, 3)
        heading = float(ego.heading_rad[step])
        ranges, hit = cast_rays(ego.xy_m[step], heading + angles, lidar.max_range_m, seg, discs)
        agents = []
        for vehicle, (xy, speed, accel, sigma) in zip(vehicles, reports, strict=True):
            if not vehicle.present[step] or not np.isfinite(xy[step]).all():
                continue
            agents.append(
                TrackedAgent(
                    track_id=vehicle.agent_id,
                    kind=AgentKind.VEHICLE,
                    x_m=float(xy[step, 0]),
                    y_m=float(xy[step, 1]),
                    heading_rad=float(vehicle.heading_rad[step]),
                    length_m=float(vehicle.length_m),
                    width_m=float(vehicle.width_m),
                    speed_mps=None if speed is None else float(speed[step]),
                    accel_mps2=None if accel is None else float(accel[step]),
                    speed_sigma_mps=None if sigma is None else float(sigma[step]),
                )
            )
        yield SensorFrame(
            time_s=float(episode.time_s[step]),
            ego_x_m=float(ego.xy_m[step, 0]),
            ego_y_m=float(ego.xy_m[step, 1]),
            ego_heading_rad=heading,
            ranges_m=np.where(hit, ranges, np.inf),
            agents=tuple(agents),
            crosswalk=episode.crosswalk,
        )
