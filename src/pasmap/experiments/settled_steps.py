"""Which steps of a tracked car may illustrate a figure: those whose tracked window is settled.

A tracker's first estimates (its warm-up) can be far off the truth: the first speed comes from two
noisy positions and the acceleration takes a second or so to follow. An example frame that shows
"the driver speeds up, a = +9.9 m/s^2" from that transient shows the filter, not the driver. The
rule here does not trust any flag of the tracker: a step is settled when the whole feature window
ending at it starts at least ``min_tracked_s`` after the track begins and, at every sample in it,
the tracked speed and acceleration agree with the truth within stated bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pasmap.actionlets import acceleration_mps2

__all__ = ["SettledRule", "settled_steps"]


@dataclass(frozen=True)
class SettledRule:
    """Bounds of a settled step.

    Attributes
    ----------
    accel_tolerance_mps2 : float
        Largest allowed |tracked - true acceleration| over the window [m/s^2].
    speed_tolerance_mps : float
        Largest allowed |tracked - true speed| over the window [m/s].
    min_tracked_s : float
        The window must start at least this long after the first sample of the track [s].
    """

    accel_tolerance_mps2: float = 1.0
    speed_tolerance_mps: float = 0.5
    min_tracked_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("accel_tolerance_mps2", "speed_tolerance_mps", "min_tracked_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")

    def describe(self) -> str:
        """The rule in words (for a figure's caption)."""
        return (
            f"example steps: tracked speed within {self.speed_tolerance_mps:g} m/s and acceleration within "
            f"{self.accel_tolerance_mps2:g} m/s$^2$ of the truth over the whole window, "
            f"window starting >= {self.min_tracked_s:g} s into the track"
        )


def settled_steps(
    time_s: ArrayLike,
    tracked_speed_mps: ArrayLike,
    tracked_accel_mps2: ArrayLike,
    true_speed_mps: ArrayLike,
    window_s: float,
    rule: SettledRule | None = None,
) -> NDArray[np.bool_]:
    """Steps whose tracked feature window is settled (see the module docstring).

    Parameters
    ----------
    time_s : array_like of shape (T,)
        Strictly increasing time stamps [s].
    tracked_speed_mps, tracked_accel_mps2 : array_like of shape (T,)
        The tracker's causal estimates.
    true_speed_mps : array_like of shape (T,)
        The true speed; the true acceleration is its backward difference (what the features
        would hold without a tracker).
    window_s : float
        Length of the feature window ending at each step [s].
    rule : SettledRule, optional

    Returns
    -------
    ndarray of shape (T,), bool
    """
    rule = rule or SettledRule()
    t = np.asarray(time_s, dtype=float)
    v_track = np.asarray(tracked_speed_mps, dtype=float)
    a_track = np.asarray(tracked_accel_mps2, dtype=float)
    v_true = np.asarray(true_speed_mps, dtype=float)
    if not (t.ndim == 1 and v_track.shape == a_track.shape == v_true.shape == t.shape):
        raise ValueError(
            f"time and the three series must have one shape (T,), got {t.shape}, {v_track.shape}, "
            f"{a_track.shape}, {v_true.shape}"
        )
    if not window_s >= 0:
        raise ValueError(f"window_s must be >= 0, got {window_s}")
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    a_true = acceleration_mps2(t, v_true)
    bad = ~(
        (np.abs(v_track - v_true) <= rule.speed_tolerance_mps) & (np.abs(a_track - a_true) <= rule.accel_tolerance_mps2)
    )
    # For each step, whether any bad sample lies in [t - window_s, t] (cumulative count).
    bad_before = np.concatenate([[0], np.cumsum(bad)])
    first = np.searchsorted(t, t - window_s - 1e-9, side="left")
    any_bad = bad_before[np.arange(t.size) + 1] - bad_before[first] > 0
    late_enough = t - window_s >= t[0] + rule.min_tracked_s - 1e-9
    return np.asarray(late_enough & ~any_bad, dtype=bool)
