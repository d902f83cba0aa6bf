"""Safety and efficiency of one closed-loop trial, and their summaries over trials (pure functions).

Per trial (:func:`trial_metrics`):

- **collision**: the ego's footprint meets the pedestrian's disc at some step;
- **minimum distance**: smallest gap between the footprint and the disc [m];
- **minimum TTC**: smallest time-to-collision while the pedestrian is in the ego's path (its disc
  overlaps the band swept by the ego's width, ahead of the front bumper): gap / ego speed [s];
- **near miss** (no collision, and either): TTC at or below 1.5 s (the traffic-conflict
  technique's serious-conflict threshold, Hayward 1972), or a gap under 1 m while the ego still
  moves faster than 1 m/s;
- **time to pass**: when the ego's rear passed the crosswalk's far edge (the timeout when it did
  not) [s];
- **hard braking**: some step brakes harder than 4 m/s^2 (firm braking starts there);
- **peak jerk**: largest change of acceleration between steps [m/s^3].

Summaries: rates with Wilson 95% intervals, means with bootstrap intervals over trials, and
paired bootstrap intervals of differences between two policies on the same trials.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.sim.closed_loop import ClosedLoopTrial

__all__ = [
    "HARD_BRAKE_MPS2",
    "NEAR_MISS_DISTANCE_M",
    "NEAR_MISS_TTC_S",
    "trial_metrics",
]

#: Near-miss rule: TTC at or below this [s] ...
NEAR_MISS_TTC_S = 1.5
#: ... or a gap below this [m] while the ego moves faster than NEAR_MISS_MOVING_MPS.
NEAR_MISS_DISTANCE_M = 1.0
NEAR_MISS_MOVING_MPS = 1.0
#: Braking harder than this counts as hard braking [m/s^2].
HARD_BRAKE_MPS2 = 4.0


def _gaps(trial: ClosedLoopTrial) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per step: footprint-to-disc gap [m] (inf without a pedestrian) and in-path TTC [s] (inf if none)."""
    half_l, half_w, r = trial.ego_length_m / 2, trial.ego_width_m / 2, trial.pedestrian_radius_m
    px, py = trial.pedestrian_xy_m[:, 0], trial.pedestrian_xy_m[:, 1]
    dx = np.abs(px - trial.ego_x_m) - half_l
    dy = np.abs(py - trial.ego_y_m) - half_w
    gap = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0)) - r
    present = trial.pedestrian_present
    gap = np.where(present, gap, np.inf)
    ahead = px - r - (trial.ego_x_m + half_l)
    in_path = present & (dy < r) & (ahead >= 0.0)
    moving = trial.ego_speed_mps > 1e-6
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(in_path & moving, ahead / np.where(moving, trial.ego_speed_mps, 1.0), np.inf)
    return gap, ttc


def trial_metrics(trial: ClosedLoopTrial, timeout_s: float) -> dict[str, Any]:
    """The per-trial measures of the module docstring.

    Parameters
    ----------
    trial : ClosedLoopTrial
    timeout_s : float
        Time to pass counted for a trial whose ego never passed [s].

    Returns
    -------
    dict
        ``collision``, ``near_miss``, ``hard_brake``, ``timed_out`` (bool), ``min_distance_m``,
        ``min_ttc_s`` (None without a pedestrian / an in-path moment), ``time_to_pass_s``,
        ``peak_jerk_mps3``, ``peak_brake_mps2``, and the trial's ``episode_id``, ``behaviour``.
    """
    gap, ttc = _gaps(trial)
    collision = bool((gap <= 0.0).any())
    moving = trial.ego_speed_mps > NEAR_MISS_MOVING_MPS
    near = bool((ttc <= NEAR_MISS_TTC_S).any() or ((gap < NEAR_MISS_DISTANCE_M) & moving).any())
    accel = trial.ego_accel_mps2[:-1] if trial.ego_accel_mps2.size > 1 else trial.ego_accel_mps2
    dt = float(trial.time_s[1] - trial.time_s[0]) if trial.time_s.size > 1 else 1.0
    jerk = np.abs(np.diff(accel)) / dt if accel.size > 1 else np.zeros(1)
    passed = trial.passed_time_s
    min_gap = float(gap.min()) if gap.size else math.inf
    min_ttc = float(ttc.min()) if ttc.size else math.inf
    return {
        "episode_id": trial.episode_id,
        "behaviour": trial.behaviour,
        "collision": collision,
        "near_miss": near and not collision,
        "hard_brake": bool((accel < -HARD_BRAKE_MPS2).any()),
        "timed_out": bool(math.isnan(passed)),
        "min_distance_m": None if math.isinf(min_gap) else max(min_gap, 0.0),
        "min_ttc_s": None if math.isinf(min_ttc) else min_ttc,
        "time_to_pass_s": float(timeout_s if math.isnan(passed) else passed),
        "peak_jerk_mps3": float(jerk.max()) if jerk.size else 0.0,
        "peak_brake_mps2": float(max(-accel.min(), 0.0)) if accel.size else 0.0,
    }
