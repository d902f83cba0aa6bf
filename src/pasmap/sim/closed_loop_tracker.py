"""The closed loop's tracker: one causal constant-acceleration Kalman filter per tracked car.

The ego of a closed-loop trial learns where the other cars are only through this filter, fed one
noisy position per step, so that what it reads equals what the open-loop study's batch tracker
(:func:`pasmap.tracking.estimate_track`) gives for the same car and noise stream.
"""

from __future__ import annotations

import math

from filterpy.common import Q_discrete_white_noise

from pasmap.tracking import TrackerConfig, initial_covariance, track_rng

__all__ = ["OnlineTrack"]

#: Steps of measurement noise drawn at once.
_NOISE_BLOCK = 64


class OnlineTrack:
    """A causal constant-acceleration Kalman filter fed one position measurement per step.

    The equations, initialisation and noise stream of :func:`pasmap.tracking.estimate_track`
    over :func:`pasmap.tracking.measure_positions`: from the second measurement on, its
    estimates equal the batch filter's (the first report comes at the second measurement).
    The batch filter's six-state covariance stays block-diagonal (x and y never mix: F, Q, H
    and R are all per axis), so the filter runs as two three-state filters in plain floats.
    """

    __slots__ = ("config", "rng", "r2", "axes", "last_z", "last_t", "n", "_q", "_noise")

    def __init__(self, config: TrackerConfig, key: str) -> None:
        self.config = config
        self.rng = track_rng(config, key)
        self.r2 = config.measurement_sigma_m**2
        self.axes: list[tuple[list[float], list[list[float]]]] = []
        self.last_z = (0.0, 0.0)
        self.last_t = 0.0
        self.n = 0
        self._q: dict[float, list[list[float]]] = {}
        self._noise: list[float] = []

    def _next_noise(self) -> tuple[float, float]:
        """The next step's position noise (x, y) [m].

        Drawn ``_NOISE_BLOCK`` steps at a time: a generator's normal draws come one after the
        other, so a block is the same stream as one draw of two per step.
        """
        if not self._noise:
            block = self.rng.normal(0.0, 1.0, size=2 * _NOISE_BLOCK) * self.config.position_noise_m
            self._noise = block.tolist()[::-1]
        return self._noise.pop(), self._noise.pop()

    def _predict_update(
        self, x: list[float], p: list[list[float]], dt: float, q: list[list[float]], z: float
    ) -> tuple[list[float], list[list[float]]]:
        h = 0.5 * dt * dt
        x0 = x[0] + dt * x[1] + h * x[2]
        x1 = x[1] + dt * x[2]
        x2 = x[2]
        # F P F^T + Q with F = [[1, dt, h], [0, 1, dt], [0, 0, 1]] (P symmetric).
        (a, b, c), (_, d, e), (_, _, f) = p
        r0 = (a + dt * b + h * c, b + dt * d + h * e, c + dt * e + h * f)
        r1 = (b + dt * c, d + dt * e, e + dt * f)
        r2 = (c, e, f)
        p00 = r0[0] + dt * r0[1] + h * r0[2] + q[0][0]
        p01 = r0[1] + dt * r0[2] + q[0][1]
        p02 = r0[2] + q[0][2]
        p11 = r1[1] + dt * r1[2] + q[1][1]
        p12 = r1[2] + q[1][2]
        p22 = r2[2] + q[2][2]
        s = p00 + self.r2
        k0, k1, k2 = p00 / s, p01 / s, p02 / s
        y = z - x0
        xs = [x0 + k0 * y, x1 + k1 * y, x2 + k2 * y]
        # Joseph form, as filterpy: (I - K H) P (I - K H)^T + K R K^T with H = [1, 0, 0], i.e.
        # P - K p0^T - p0 K^T + (P00 + R) K K^T for the first column p0.
        # Entry (i, j): full[i][j] - k[i] p0[j] - p0[i] k[j] + s k[i] k[j], written out.
        sk0, sk1, sk2 = s * k0, s * k1, s * k2
        pn = [
            [
                p00 - k0 * p00 - p00 * k0 + sk0 * k0,
                p01 - k0 * p01 - p00 * k1 + sk0 * k1,
                p02 - k0 * p02 - p00 * k2 + sk0 * k2,
            ],
            [
                p01 - k1 * p00 - p01 * k0 + sk1 * k0,
                p11 - k1 * p01 - p01 * k1 + sk1 * k1,
                p12 - k1 * p02 - p01 * k2 + sk1 * k2,
            ],
            [
                p02 - k2 * p00 - p02 * k0 + sk2 * k0,
                p12 - k2 * p01 - p02 * k1 + sk2 * k1,
                p22 - k2 * p02 - p02 * k2 + sk2 * k2,
            ],
        ]
        return xs, pn

    def measure(self, t: float, x: float, y: float) -> tuple[float, float, float, float, float] | None:
        """Take the step's measurement; the estimate (x, y, speed, accel along travel, speed sigma) or None."""
        nx, ny = self._next_noise()
        z = (x + nx, y + ny)
        self.n += 1
        if self.n == 1:
            self.last_z, self.last_t = z, t
            return None
        if not self.axes:
            # Two-point start under the covariance it really has (tracking.initial_covariance).
            dt0 = t - self.last_t
            p0 = initial_covariance(self.config.measurement_sigma_m, dt0, self.config.initial_accel_sigma_mps2).tolist()
            self.axes = [([z[i], (z[i] - self.last_z[i]) / dt0, 0.0], [row[:] for row in p0]) for i in range(2)]
        else:
            dt = round(float(t - self.last_t), 9)
            q = self._q.get(dt)
            if q is None:
                q = self._q[dt] = Q_discrete_white_noise(dim=3, dt=dt, var=self.config.jerk_noise_mps3**2).tolist()
            self.axes = [self._predict_update(xa, pa, dt, q, z[i]) for i, (xa, pa) in enumerate(self.axes)]
        self.last_z, self.last_t = z, t
        (px, vx, ax), (py, vy, ay) = self.axes[0][0], self.axes[1][0]
        speed = math.hypot(vx, vy)
        d = max(speed, 1e-6)
        sigma = math.sqrt(max(self.axes[0][1][1][1], self.axes[1][1][1][1]))
        return px, py, speed, (ax * vx + ay * vy) / d, sigma
