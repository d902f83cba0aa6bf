"""Measurements on simulated (or any) tracks that describe the driver population.

Only plain functions of a track's speeds and time stamps, so they apply to the true tracks of the
simulator as well as to real data.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["peak_deceleration_mps2"]


def peak_deceleration_mps2(time_s: ArrayLike, speed_mps: ArrayLike, window_s: float = 0.5) -> float:
    """Peak over a trial of the running mean deceleration over ``window_s`` [m/s^2].

    The mean deceleration over a window ``[t_i, t_j]`` is ``(v_i - v_j) / (t_j - t_i)``: the running
    mean of the acceleration over the window, negated. The window ends at the first sample at least
    ``window_s`` after ``t_i`` (exactly ``window_s`` on a regular time base that divides it).
    Windows are the ones that fit inside the track.

    Parameters
    ----------
    time_s : array_like of shape (T,)
        Strictly increasing time stamps [s].
    speed_mps : array_like of shape (T,)
        Speed [m/s].
    window_s : float
        Averaging window [s] (0.5 s by default).

    Returns
    -------
    float
        The largest mean deceleration (positive when the car slows; 0.0 when the track is shorter
        than the window or the car never slows) [m/s^2].

    Raises
    ------
    ValueError
        If the shapes differ or ``window_s`` is not positive.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    if t.shape != v.shape or t.ndim != 1:
        raise ValueError(f"time_s and speed_mps must be 1-D of the same shape, got {t.shape}, {v.shape}")
    if not window_s > 0:
        raise ValueError(f"window_s must be positive, got {window_s}")
    # Index of the window's end for each start (tolerance: float time stamps on a 30 Hz base).
    end = np.searchsorted(t, t + window_s - 1e-9)
    ok = end < t.size
    if not ok.any():
        return 0.0
    start = np.flatnonzero(ok)
    decel = (v[start] - v[end[ok]]) / (t[end[ok]] - t[start])
    return float(max(decel.max(), 0.0))
