"""Closed forms of the planner: stopping distance, the speed it allows, IDM's free-road term."""

from __future__ import annotations

import math

__all__ = ["idm_free_acceleration_mps2", "safe_speed_mps", "stopping_distance_m"]


def stopping_distance_m(speed_mps: float, decel_mps2: float, reaction_time_s: float) -> float:
    """Distance covered from a perception change to standstill: ``v^2 / (2 b) + v t_r`` [m].

    Parameters
    ----------
    speed_mps : float
        Speed when the change is perceived [m/s] (>= 0).
    decel_mps2 : float
        Constant braking deceleration once braking [m/s^2] (> 0).
    reaction_time_s : float
        Time at constant speed before braking starts [s] (>= 0).
    """
    v = max(float(speed_mps), 0.0)
    return v * v / (2.0 * decel_mps2) + v * reaction_time_s


def safe_speed_mps(distance_m: float, decel_mps2: float, reaction_time_s: float) -> float:
    """The highest speed whose stopping distance is at most ``distance_m`` [m/s].

    The positive root of ``v^2 / (2 b) + v t_r = d``: ``b (sqrt(t_r^2 + 2 d / b) - t_r)``;
    0 for ``d <= 0``. The inverse of :func:`stopping_distance_m`.
    """
    d = float(distance_m)
    if d <= 0.0:
        return 0.0
    b, tr = decel_mps2, reaction_time_s
    # Written as 2 d / (t_r + sqrt(t_r^2 + 2 d / b)): no cancellation when d is small.
    return 2.0 * d / (tr + math.sqrt(tr * tr + 2.0 * d / b))


def idm_free_acceleration_mps2(
    speed_mps: float, desired_speed_mps: float, max_accel_mps2: float, exponent: float = 4.0
) -> float:
    """IDM's free-road acceleration ``a (1 - (v / v0)^delta)`` (Treiber, Hennecke, Helbing 2000) [m/s^2]."""
    if desired_speed_mps <= 0.0:
        return -max_accel_mps2 if speed_mps > 0 else 0.0
    return max_accel_mps2 * (1.0 - (max(speed_mps, 0.0) / desired_speed_mps) ** exponent)
