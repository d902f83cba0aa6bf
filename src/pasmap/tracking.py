"""What the ego's tracker reports about another car: noisy positions, causally filtered.

The ego never reads another car's speed or acceleration off a speedometer: it tracks the car's
position (lidar clusters, camera boxes) and estimates motion from that. This module draws the
position measurements (true position plus Gaussian noise) and runs a constant-acceleration
Kalman filter (filterpy) over them, forward in time only, so that an estimate at step t uses
measurements up to t and nothing later.

The driver features of the people-as-sensors method are computed from this estimate; the true
track stays with the episode for scoring.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike, NDArray

__all__ = ["TrackEstimate", "TrackerConfig", "estimate_track", "measure_positions", "track_rng"]


@dataclass(frozen=True)
class TrackerConfig:
    """Measurement noise and motion model of the ego's tracker of another car.

    Attributes
    ----------
    position_noise_m : float
        Standard deviation of each position coordinate of a measurement [m]. Automotive lidar
        object trackers report centroid errors of roughly 0.1-0.3 m (stated assumption, see
        ``docs/simulator.md``); 0 disables the noise (the filter still runs).
    jerk_noise_mps3 : float
        Standard deviation of the white-noise jerk of the constant-acceleration model [m/s^3].
        Larger values follow braking onsets faster and pass more measurement noise through.
    initial_speed_sigma_mps : float
        Prior uncertainty of the first velocity estimate [m/s] (the first velocity is taken
        from the first two measurements).
    seed : int
        Seeds the measurement noise together with the episode id (see :func:`track_rng`).
    """

    position_noise_m: float = 0.2
    jerk_noise_mps3: float = 0.5
    initial_speed_sigma_mps: float = 2.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.position_noise_m >= 0:
            raise ValueError(f"position_noise_m must be >= 0, got {self.position_noise_m}")
        if not self.jerk_noise_mps3 > 0:
            raise ValueError(f"jerk_noise_mps3 must be positive, got {self.jerk_noise_mps3}")
        if not self.initial_speed_sigma_mps > 0:
            raise ValueError(f"initial_speed_sigma_mps must be positive, got {self.initial_speed_sigma_mps}")


@dataclass(frozen=True)
class TrackEstimate:
    """Causal tracker output for one car over T steps.

    Attributes
    ----------
    xy_m : ndarray of shape (T, 2)
        Filtered position [m].
    velocity_xy_mps : ndarray of shape (T, 2)
        Filtered velocity [m/s].
    speed_mps : ndarray of shape (T,)
        Norm of the velocity [m/s].
    accel_mps2 : ndarray of shape (T,)
        Acceleration along the direction of travel [m/s^2] (negative when braking).
    """

    xy_m: NDArray[np.float64]
    velocity_xy_mps: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    accel_mps2: NDArray[np.float64]


def track_rng(config: TrackerConfig, episode_id: str) -> np.random.Generator:
    """A generator for one episode's measurement noise: the same (seed, id) gives the same noise."""
    return np.random.default_rng(np.random.SeedSequence([config.seed, zlib.crc32(episode_id.encode("utf-8"))]))


def measure_positions(
    xy_m: ArrayLike, config: TrackerConfig, rng: np.random.Generator
) -> NDArray[np.float64]:
    """True positions plus independent Gaussian noise of ``position_noise_m`` per coordinate."""
    xy = np.asarray(xy_m, dtype=float)
    return xy + rng.normal(0.0, 1.0, size=xy.shape) * config.position_noise_m


def _transition(dt_s: float) -> NDArray[np.float64]:
    block = np.array([[1.0, dt_s, 0.5 * dt_s * dt_s], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])
    return np.kron(np.eye(2), block)


def estimate_track(
    time_s: ArrayLike, measured_xy_m: ArrayLike, config: TrackerConfig
) -> TrackEstimate:
    """Run the constant-acceleration Kalman filter forward over position measurements.

    State per axis: position, velocity, acceleration (x block then y block). The filter starts
    at the first measurement with the velocity of the first two measurements, zero acceleration,
    and the uncertainties of the configuration. Every estimate uses measurements up to its own
    step only.

    Parameters
    ----------
    time_s : array_like of shape (T,)
        Strictly increasing measurement times [s]; steps may be uneven.
    measured_xy_m : array_like of shape (T, 2)
        Position measurements [m].
    config : TrackerConfig

    Returns
    -------
    TrackEstimate

    Raises
    ------
    ValueError
        On mismatched shapes, fewer than two steps, non-increasing times or non-finite values.
    """
    t = np.asarray(time_s, dtype=float)
    z = np.asarray(measured_xy_m, dtype=float)
    if t.ndim != 1 or t.size < 2 or z.shape != (t.size, 2):
        raise ValueError(f"need time_s of shape (T,) with T >= 2 and measured_xy_m of shape (T, 2), got {t.shape}, {z.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(z))):
        raise ValueError("time_s and measured_xy_m must be finite")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ValueError("time_s must be strictly increasing")
    sigma = max(config.position_noise_m, 1e-3)  # a perfect sensor still needs a proper R
    kf = KalmanFilter(dim_x=6, dim_z=2)
    kf.H = np.array([[1.0, 0, 0, 0, 0, 0], [0, 0, 0, 1.0, 0, 0]])
    kf.R = np.eye(2) * sigma**2
    v0 = (z[1] - z[0]) / dt[0]
    kf.x = np.array([z[0, 0], v0[0], 0.0, z[0, 1], v0[1], 0.0])
    p_block = np.diag([sigma**2, config.initial_speed_sigma_mps**2, 3.0**2])
    kf.P = np.kron(np.eye(2), p_block)
    cache: dict[float, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    states = np.empty((t.size, 6))
    states[0] = kf.x
    for step in range(1, t.size):
        key = round(float(dt[step - 1]), 9)
        if key not in cache:
            q = Q_discrete_white_noise(dim=3, dt=key, var=config.jerk_noise_mps3**2, block_size=2, order_by_dim=True)
            cache[key] = (_transition(key), q)
        kf.F, kf.Q = cache[key]
        kf.predict()
        kf.update(z[step])
        states[step] = kf.x
    xy = states[:, [0, 3]]
    velocity = states[:, [1, 4]]
    accel_xy = states[:, [2, 5]]
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    direction = velocity / np.maximum(speed, 1e-6)[:, None]
    accel = np.sum(accel_xy * direction, axis=1)
    return TrackEstimate(xy_m=xy, velocity_xy_mps=velocity, speed_mps=speed, accel_mps2=accel)
