"""What the ego's tracker reports about another car: noisy positions, causally filtered.

The ego never reads another car's speed or acceleration off a speedometer: it tracks the car's
position (lidar clusters, camera boxes) and estimates motion from that. This module draws the
position measurements (true position plus Gaussian noise) and runs a constant-acceleration
Kalman filter (filterpy) over them, forward in time only, so that an estimate at step t uses
measurements up to t and nothing later.

The filter starts as a tracker does: at the second measurement, with the position of that
measurement, the velocity of two-point differencing and zero acceleration, under the covariance
these estimates actually have (:func:`initial_covariance`). Until its speed standard deviation
falls below ``TrackerConfig.settled_speed_sigma_mps`` the estimate is not read as behaviour
(:func:`settled_since`): a warm-up transient is not a driver braking.

The driver features of the people-as-sensors method are computed from this estimate; the true
track stays with the episode for scoring.
"""

from __future__ import annotations

import threading
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ConstantAccelerationFilter",
    "TrackEstimate",
    "TrackerConfig",
    "along_track",
    "estimate_track",
    "initial_covariance",
    "measure_positions",
    "settled_since",
    "track_rng",
]


@dataclass(frozen=True)
class TrackerConfig:
    """Measurement noise, motion model and settling bound of the ego's tracker of another car.

    Attributes
    ----------
    position_noise_m : float
        Standard deviation of each position coordinate of a measurement [m]. Automotive lidar
        object trackers report centroid errors of roughly 0.1-0.3 m (stated assumption, see
        ``docs/simulator.md``); 0 disables the noise (the filter still runs).
    jerk_noise_mps3 : float
        Standard deviation of the white-noise jerk of the constant-acceleration model [m/s^3].
        Larger values follow braking onsets faster and pass more measurement noise through.
    initial_accel_sigma_mps2 : float
        Prior standard deviation of the acceleration when the filter starts [m/s^2] (nothing
        measures it before the third measurement; 3 m/s^2 spans ordinary braking and
        accelerating).
    settled_speed_sigma_mps : float
        A track is read as behaviour only once the filter's speed standard deviation (from its
        covariance) is at most this [m/s]. The default 0.8 m/s is 1.5 times the steady-state
        deviation with the defaults (0.52 m/s at 30 Hz, 0.2 m noise, 0.5 m/s^3 jerk); the
        filter gets there 0.33 s after the first measurement at 30 Hz (0.38 s at DUT's
        23.98 Hz), where the two-point start alone has 8.5 m/s.
    seed : int
        Seeds the measurement noise together with the episode id (see :func:`track_rng`).
    """

    position_noise_m: float = 0.2
    jerk_noise_mps3: float = 0.5
    initial_accel_sigma_mps2: float = 3.0
    settled_speed_sigma_mps: float = 0.8
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.position_noise_m >= 0:
            raise ValueError(f"position_noise_m must be >= 0, got {self.position_noise_m}")
        for name in ("jerk_noise_mps3", "initial_accel_sigma_mps2", "settled_speed_sigma_mps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")

    @property
    def measurement_sigma_m(self) -> float:
        """The filter's measurement standard deviation [m] (a perfect sensor still needs a proper R)."""
        return max(self.position_noise_m, 1e-3)


@dataclass(frozen=True)
class TrackEstimate:
    """Causal tracker output for one car over T steps.

    Attributes
    ----------
    xy_m : ndarray of shape (T, 2)
        Filtered position [m] (step 0: the first measurement).
    velocity_xy_mps : ndarray of shape (T,  2)
        Filtered velocity [m/s] (step 0: 0, unknown before a second measurement).
    speed_mps : ndarray of shape (T,)
        Norm of the velocity [m/s].
    accel_mps2 : ndarray of shape (T,)
        Acceleration along the direction of travel [m/s^2] (negative when braking).
    speed_sigma_mps : ndarray of shape (T,)
        Standard deviation of the speed estimate [m/s] from the filter's covariance (the larger
        of the two velocity axes' deviations; inf at step 0).
    """

    xy_m: NDArray[np.float64]
    velocity_xy_mps: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    accel_mps2: NDArray[np.float64]
    speed_sigma_mps: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


def track_rng(config: TrackerConfig, episode_id: str) -> np.random.Generator:
    """A generator for one episode's measurement noise: the same (seed, id) gives the same noise."""
    return np.random.default_rng(np.random.SeedSequence([config.seed, zlib.crc32(episode_id.encode("utf-8"))]))


def measure_positions(xy_m: ArrayLike, config: TrackerConfig, rng: np.random.Generator) -> NDArray[np.float64]:
    """True positions plus independent Gaussian noise of ``position_noise_m`` per coordinate."""
    xy = np.asarray(xy_m, dtype=float)
    return xy + rng.normal(0.0, 1.0, size=xy.shape) * config.position_noise_m


def _transition(dt_s: float) -> NDArray[np.float64]:
    block = np.array([[1.0, dt_s, 0.5 * dt_s * dt_s], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])
    return np.kron(np.eye(2), block)


def initial_covariance(sigma_m: float, dt_s: float, accel_sigma_mps2: float) -> NDArray[np.float64]:
    """Covariance of the two-point start, per axis (position, velocity, acceleration), shape (3, 3).

    With measurements ``z0 = p - v dt + a dt^2 / 2 + n0`` and ``z1 = p + n1`` (noise of standard
    deviation ``sigma_m``, acceleration of prior deviation ``accel_sigma_mps2``), the start
    ``p = z1``, ``v = (z1 - z0) / dt``, ``a = 0`` has errors ``n1``,
    ``(n1 - n0) / dt - a dt / 2`` and ``-a``, hence

    ``[[s^2, s^2/dt, 0], [s^2/dt, 2 s^2/dt^2 + sa^2 dt^2/4, sa^2 dt/2], [0, sa^2 dt/2, sa^2]]``.
    """
    s2, a2 = sigma_m * sigma_m, accel_sigma_mps2 * accel_sigma_mps2
    return np.array(
        [
            [s2, s2 / dt_s, 0.0],
            [s2 / dt_s, 2.0 * s2 / (dt_s * dt_s) + a2 * dt_s * dt_s / 4.0, a2 * dt_s / 2.0],
            [0.0, a2 * dt_s / 2.0, a2],
        ]
    )


class ConstantAccelerationFilter:
    """The tracker of one car, one measurement at a time (the batch and the online mapper share it).

    State per axis: position, velocity, acceleration (x block then y block). The first
    measurement only gives a position; the second starts the filter by two-point differencing
    under :func:`initial_covariance`; every later one is a predict-update step of filterpy's
    ``KalmanFilter``.

    Parameters
    ----------
    config : TrackerConfig
    """

    def __init__(self, config: TrackerConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget the track (the next measurement is a first one)."""
        self._kf: KalmanFilter | None = None
        self._first: tuple[float, NDArray[np.float64]] | None = None
        self._last_time_s = float("-inf")

    def copy(self) -> ConstantAccelerationFilter:
        """An independent copy (for updates that must be undone)."""
        other = ConstantAccelerationFilter(self.config)
        if self._first is not None:
            other._first = (self._first[0], self._first[1].copy())
        if self._kf is not None:
            other._kf = self._new_filter(self._kf.x.copy(), self._kf.P.copy())
            other._last_time_s = self._last_time_s
        return other

    def _new_filter(self, x: NDArray[np.float64], p: NDArray[np.float64]) -> KalmanFilter:
        kf = KalmanFilter(dim_x=6, dim_z=2)
        kf.H = _H.copy()
        kf.R = _measurement_covariance(self.config)
        kf.x, kf.P = x, p
        return kf

    def update(self, time_s: float, xy_m: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        """Take one measurement; return the state (6,) and the speed standard deviation [m/s].

        Raises
        ------
        ValueError
            If ``time_s`` does not increase or the measurement is not finite.
        """
        z = np.asarray(xy_m, dtype=float)
        if not (np.isfinite(time_s) and np.all(np.isfinite(z))):
            raise ValueError("time_s and measured_xy_m must be finite")
        if self._first is None:
            self._first = (float(time_s), z.copy())
            return np.array([z[0], 0.0, 0.0, z[1], 0.0, 0.0]), float("inf")
        kf = self._kf
        last = self._first[0] if kf is None else self._last_time_s
        dt = float(time_s) - last
        if not dt > 0:
            raise ValueError("time_s must be strictly increasing")
        if kf is None:
            z0 = self._first[1]
            v0 = (z - z0) / dt
            p0 = _start_covariance(self.config, dt)
            kf = self._kf = self._new_filter(np.array([z[0], v0[0], 0.0, z[1], v0[1], 0.0]), p0)
        else:
            kf.F, kf.Q = _motion(self.config, round(dt, 9))
            _predict_update(kf, z)
        self._last_time_s = float(time_s)
        return kf.x.copy(), _speed_sigma(kf.P)


_EYE6 = np.eye(6)
_H = np.array([[1.0, 0, 0, 0, 0, 0], [0, 0, 0, 1.0, 0, 0]])


def _start_covariance(config: TrackerConfig, dt_s: float) -> NDArray[np.float64]:
    """The filter's covariance at its start, a first step of ``dt_s`` (:func:`initial_covariance` per axis)."""
    block = initial_covariance(config.measurement_sigma_m, dt_s, config.initial_accel_sigma_mps2)
    return np.asarray(np.kron(np.eye(2), block), dtype=np.float64)


def _measurement_covariance(config: TrackerConfig) -> NDArray[np.float64]:
    return np.eye(2) * config.measurement_sigma_m**2


@lru_cache(maxsize=256)
def _motion(config: TrackerConfig, dt_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Transition F and process noise Q of a step of ``dt_s`` (rounded to 1 ns by the callers), read-only."""
    f = _transition(dt_s)
    q = Q_discrete_white_noise(dim=3, dt=dt_s, var=config.jerk_noise_mps3**2, block_size=2, order_by_dim=True)
    f.flags.writeable = False
    q.flags.writeable = False
    return f, q


def _speed_sigma(p: NDArray[np.float64]) -> float:
    """Speed standard deviation of a covariance: the larger of the two velocity axes' [m/s]."""
    return float(np.sqrt(max(p[1, 1], p[4, 4])))


def _predict_update(kf: KalmanFilter, z: NDArray[np.float64]) -> None:
    """``kf.predict()`` then ``kf.update(z)``: filterpy's arithmetic, the same products in the same
    order (so the same bits), without its bookkeeping (priors, posteriors, deep copies), which
    costs more than the products on a 6-state filter run once per step.
    """
    gain, kf.P = _covariance_step(kf.F, kf.P, kf.Q, kf.H, kf.R)
    kf.x = _state_step(kf.F, kf.H, gain, kf.x, z)


def _covariance_step(
    f: NDArray[np.float64],
    p: NDArray[np.float64],
    q: NDArray[np.float64],
    h: NDArray[np.float64],
    r: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The gain and the updated covariance of one predict-update step (they do not read ``z``)."""
    p = np.dot(np.dot(f, p), f.T) + q  # filterpy multiplies by alpha_sq = 1 first: exact
    pht = np.dot(p, h.T)
    gain = np.dot(pht, np.linalg.inv(np.dot(h, pht) + r))
    i_kh = _EYE6 - np.dot(gain, h)
    return gain, np.dot(np.dot(i_kh, p), i_kh.T) + np.dot(np.dot(gain, r), gain.T)


def _state_step(
    f: NDArray[np.float64],
    h: NDArray[np.float64],
    gain: NDArray[np.float64],
    x: NDArray[np.float64],
    z: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The state after one predict-update step with the step's ``gain``."""
    x = np.dot(f, x)
    return x + np.dot(gain, z - np.dot(h, x))


class _CovarianceChain:
    """The motion, gain and covariance of each predict-update step of filters started alike.

    A Kalman filter's covariance and gain do not read the measurements, only the steps' lengths:
    tracks measured at the same times share them, so :func:`estimate_track` computes them once
    (with :func:`_covariance_step`, the same products as the filter) and only the states per track.
    The chain keeps the steps of the last track it was asked for; another track's steps are
    computed from where the two first differ.
    """

    def __init__(self, config: TrackerConfig, dt_s: float) -> None:
        self.config = config
        self.p0 = _start_covariance(config, dt_s)
        self._r = _measurement_covariance(config)
        self._keys: list[float] = []
        self._steps: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]] = []
        self._lock = threading.Lock()  # a Dask worker runs tasks in threads

    def steps(self, keys: list[float]) -> tuple[list[Any], list[Any], list[Any]]:
        """(F, gain, posterior covariance) of the steps of lengths ``keys`` [s] (rounded as the filter does)."""
        with self._lock:
            same = 0
            for kept, key in zip(self._keys, keys, strict=False):  # the common prefix
                if kept != key:
                    break
                same += 1
            del self._keys[same:], self._steps[same:]
            p = self._steps[-1][2] if self._steps else self.p0
            for key in keys[same:]:
                f, q = _motion(self.config, key)
                gain, p = _covariance_step(f, p, q, _H, self._r)
                self._keys.append(key)
                self._steps.append((f, gain, p))
            kept_steps = self._steps[: len(keys)]
        return [m[0] for m in kept_steps], [m[1] for m in kept_steps], [m[2] for m in kept_steps]


_CHAINS: dict[tuple[TrackerConfig, float], _CovarianceChain] = {}
_CHAINS_LOCK = threading.Lock()


def _chain(config: TrackerConfig, dt_s: float) -> _CovarianceChain:
    """The chain of filters started with a first step of ``dt_s`` (a few dozen kept per process)."""
    with _CHAINS_LOCK:
        chain = _CHAINS.get((config, dt_s))
        if chain is None:
            if len(_CHAINS) >= 32:
                _CHAINS.clear()
            chain = _CHAINS[(config, dt_s)] = _CovarianceChain(config, dt_s)
        return chain


def along_track(state: NDArray[np.float64]) -> tuple[float, float]:
    """Speed [m/s] and acceleration along the direction of travel [m/s^2] of a state (6,)."""
    vx, vy, ax, ay = float(state[1]), float(state[4]), float(state[2]), float(state[5])
    speed = float(np.hypot(vx, vy))
    scale = max(speed, 1e-6)
    return speed, (ax * vx + ay * vy) / scale


def estimate_track(time_s: ArrayLike, measured_xy_m: ArrayLike, config: TrackerConfig) -> TrackEstimate:
    """Run the constant-acceleration Kalman filter forward over position measurements.

    See :class:`ConstantAccelerationFilter`: step 0 holds the first measurement with zero
    velocity (unknown) and an infinite speed deviation; the filter starts at step 1. Every
    estimate uses measurements up to its own step only.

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
        raise ValueError(
            f"need time_s of shape (T,) with T >= 2 and measured_xy_m of shape (T, 2), got {t.shape}, {z.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(z))):
        raise ValueError("time_s and measured_xy_m must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("time_s must be strictly increasing")
    # ConstantAccelerationFilter.update step by step, with the covariance chain looked up.
    dt_s = float(t[1]) - float(t[0])
    chain = _chain(config, dt_s)
    motions, gains, covariances = chain.steps(
        [round(float(b) - float(a), 9) for a, b in zip(t[1:-1], t[2:], strict=True)]
    )
    states = np.empty((t.size, 6))
    sigma = np.empty(t.size)
    states[0], sigma[0] = np.array([z[0, 0], 0.0, 0.0, z[0, 1], 0.0, 0.0]), float("inf")
    v0 = (z[1] - z[0]) / dt_s
    x = np.array([z[1, 0], v0[0], 0.0, z[1, 1], v0[1], 0.0])
    states[1], sigma[1] = x, _speed_sigma(chain.p0)
    for step, f, gain, p in zip(range(2, t.size), motions, gains, covariances, strict=True):
        x = _state_step(f, _H, gain, x, z[step])
        states[step], sigma[step] = x, _speed_sigma(p)
    xy = states[:, [0, 3]]
    velocity = states[:, [1, 4]]
    # along_track of every state at once (the same arithmetic)
    speed = np.hypot(states[:, 1], states[:, 4])
    accel = (states[:, 2] * states[:, 1] + states[:, 5] * states[:, 4]) / np.maximum(speed, 1e-6)
    return TrackEstimate(
        xy_m=xy,
        velocity_xy_mps=velocity,
        speed_mps=speed,
        accel_mps2=accel,
        speed_sigma_mps=sigma,
    )


def settled_since(time_s: ArrayLike, speed_sigma_mps: ArrayLike, bound_mps: float) -> NDArray[np.float64]:
    """Per step, when the current run of settled estimates began [s]; inf where not settled.

    An estimate is settled when its speed deviation is at most ``bound_mps``. Causal: the value
    at step t reads deviations up to t only, and a deviation that rises again (a re-acquired
    track) restarts the run.

    Returns
    -------
    ndarray of shape (T,)
    """
    t = np.asarray(time_s, dtype=float)
    settled = np.asarray(speed_sigma_mps, dtype=float) <= bound_mps
    out = np.full(t.shape, np.inf)
    start = np.inf
    for step in range(t.size):
        if not settled[step]:
            start = np.inf
        elif start == np.inf:
            start = float(t[step])
        out[step] = start
    return out
