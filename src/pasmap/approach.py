"""Summaries of an observed driver's approach so far: what the last 0.5 s window does not hold.

The window features of :mod:`pasmap.actionlets` see 0.5 s of speed and acceleration. A driver
who has been easing off for two seconds looks, in that window, like one cruising a little
slower. These summaries read the whole settled history of the track, causally (a summary at
time t uses the tracker's estimates up to t only):

``speed_drop_mps``
    The highest speed since the history began minus the speed now (>= 0).
``mean_accel_1s_mps2``, ``mean_accel_2s_mps2``
    Mean acceleration over the last 1 s and 2 s: the speed change over the interval divided by
    its length (the interval starts no earlier than the history; 0 at its first step).
``time_since_peak_s``
    Time since that highest speed [s]: how long the driver has been slowing, if at all.

The history begins where the tracker's estimate settled (:func:`pasmap.tracking.settled_since`),
so that a warm-up transient is not read as a speed drop. The batch function and the online
accumulator give the same numbers (tested); the online mapper's track buffer must then keep the
last :data:`HISTORY_S` seconds.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "APPROACH_FEATURES",
    "APPROACH_FEATURE_SETS",
    "HISTORY_S",
    "MEAN_ACCEL_SPANS_S",
    "RunningPeak",
    "approach_features",
    "mean_accel_mps2",
    "model_inputs",
]

#: Names of the summaries, in column order.
APPROACH_FEATURES = ("speed_drop_mps", "mean_accel_1s_mps2", "mean_accel_2s_mps2", "time_since_peak_s")
#: Spans of the mean accelerations [s].
MEAN_ACCEL_SPANS_S = (1.0, 2.0)
#: History a buffer must hold to compute every summary [s].
HISTORY_S = max(MEAN_ACCEL_SPANS_S)
#: Feature sets (:class:`pasmap.imputation.ImputationConfig` ``feature_set``) whose input rows are
#: the window features followed by the approach summaries: "approach" reads all of them,
#: "approach_summary" the distance, the newest speed and acceleration and the summaries.
APPROACH_FEATURE_SETS = ("approach", "approach_summary")


def model_inputs(window_features: ArrayLike, approach: ArrayLike | None, feature_set: str) -> NDArray[np.float64]:
    """The rows a model of ``feature_set`` reads: the window features, with the summaries appended if it needs them.

    Parameters
    ----------
    window_features : array_like of shape (N, 1 + 2 n_samples)
    approach : array_like of shape (N, len(APPROACH_FEATURES)), or None
        Needed only for the approach feature sets.
    feature_set : str
    """
    window = np.asarray(window_features, dtype=float)
    if feature_set not in APPROACH_FEATURE_SETS:
        return window
    if approach is None:
        raise ValueError(f"feature_set {feature_set!r} reads the approach summaries, none were given")
    summaries = np.asarray(approach, dtype=float)
    if summaries.shape != (window.shape[0], len(APPROACH_FEATURES)):
        raise ValueError(
            f"approach summaries must have shape ({window.shape[0]}, {len(APPROACH_FEATURES)}), got {summaries.shape}"
        )
    return np.concatenate([window, summaries], axis=1)


def mean_accel_mps2(
    now_s: float, start_s: float, span_s: float, time_s: NDArray[np.float64], speed_mps: NDArray[np.float64]
) -> float:
    """Speed change over ``[max(now - span, start), now]`` divided by its length (0 if it is empty).

    ``time_s``/``speed_mps`` must hold the samples around both ends (speeds are interpolated).
    """
    begin = max(now_s - span_s, start_s)
    if not now_s > begin:
        return 0.0
    v = np.interp([begin, now_s], time_s, speed_mps)
    return float((v[1] - v[0]) / (now_s - begin))


class RunningPeak:
    """The highest speed since the history began and when it was reached (online and batch share it)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the history."""
        self.start_s = float("inf")
        self.peak_mps = float("-inf")
        self.peak_time_s = float("nan")

    def copy(self) -> RunningPeak:
        """An independent copy."""
        other = RunningPeak()
        other.start_s, other.peak_mps, other.peak_time_s = self.start_s, self.peak_mps, self.peak_time_s
        return other

    def update(self, time_s: float, speed_mps: float, start_s: float) -> None:
        """Take one settled estimate; a new ``start_s`` (a restarted history) resets the peak."""
        if start_s != self.start_s:
            self.start_s, self.peak_mps, self.peak_time_s = start_s, float("-inf"), float("nan")
        if not np.isfinite(start_s):
            return
        if speed_mps > self.peak_mps:
            self.peak_mps, self.peak_time_s = float(speed_mps), float(time_s)

    def summaries(self, time_s: float, speed_mps: float) -> tuple[float, float]:
        """``(speed_drop_mps, time_since_peak_s)`` now; zeros before any settled estimate."""
        if not np.isfinite(self.peak_mps):
            return 0.0, 0.0
        return self.peak_mps - float(speed_mps), float(time_s) - self.peak_time_s


def approach_features(time_s: ArrayLike, speed_mps: ArrayLike, start_s: ArrayLike) -> NDArray[np.float64]:
    """The approach summaries at every step of one track, shape (T, len(APPROACH_FEATURES)).

    Parameters
    ----------
    time_s : array_like of shape (T,)
        Strictly increasing time stamps [s].
    speed_mps : array_like of shape (T,)
        The tracker's speed estimate [m/s].
    start_s : array_like of shape (T,)
        Per step, when the history that counts began [s] (the settled run's start; inf where
        the estimate has not settled: the summaries are 0 there).

    Returns
    -------
    ndarray of shape (T, 4)
        Columns as :data:`APPROACH_FEATURES`.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    start = np.asarray(start_s, dtype=float)
    if not (t.ndim == 1 and v.shape == t.shape and start.shape == t.shape):
        raise ValueError(
            f"time_s, speed_mps and start_s must have the same shape (T,), got {t.shape}, {v.shape}, {start.shape}"
        )
    out = np.zeros((t.size, len(APPROACH_FEATURES)))
    peak = RunningPeak()
    for step in range(t.size):
        peak.update(float(t[step]), float(v[step]), float(start[step]))
        if not np.isfinite(start[step]):
            continue
        drop, since = peak.summaries(float(t[step]), float(v[step]))
        accel = [mean_accel_mps2(float(t[step]), float(start[step]), span, t, v) for span in MEAN_ACCEL_SPANS_S]
        out[step] = (drop, *accel, since)
    return out
