"""Warnings without learning: two rules on the tracker's estimate and two ceilings.

Scored exactly like the maps' frame scores (:mod:`pasmap.evaluation.driver_evidence`), so each
rule is a frame score in [0, 1], 0 in a frame without any pedestrian cell (as a map's largest
probability over no cell is 0: a warning about a hidden pedestrian needs somewhere to hide):

- ``rule_speed_drop``: the running maximum of the tracker's speed since the feature window became
  valid, minus the speed now [m/s];
- ``rule_mean_decel_1s``: minus the mean of the tracker's acceleration over the last second
  [m/s^2] (samples ``t - 1 s < t' <= t``);
- ``always_warn``: 1 at every step with a pedestrian cell: the first hidden scored step warns, the
  bound of any causal warning;
- ``driver_reaction_oracle`` (simulator): 1 from the step at which the observed driver's
  trajectory departs from the same trial without the pedestrian (:mod:`pasmap.sim.reaction`).

A rule's value ``r`` becomes the score ``1 / (1 + exp(-r))``: monotone (thresholds and rankings
are the rule's own), and the log-odds histograms then bin ``r`` itself in steps of 0.02 units.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ALWAYS_WARN",
    "CEILINGS",
    "ORACLE",
    "RULES",
    "always_warn_scores",
    "extra_frame_scores",
    "mean_deceleration_mps2",
    "onset_scores",
    "rule_frame_scores",
    "score_from_rule",
    "speed_drop_mps",
]

ALWAYS_WARN = "always_warn"
ORACLE = "driver_reaction_oracle"
#: Ceilings: fixed scores of 0 and 1, threshold 0.5 (nothing to calibrate).
CEILINGS = (ALWAYS_WARN, ORACLE)
#: Rules on the tracker's estimate; their thresholds are fixed like every method's.
RULES = ("rule_speed_drop", "rule_mean_decel_1s")
#: The fixed threshold of a ceiling's 0/1 score.
CEILING_THRESHOLD = 0.5


def speed_drop_mps(speed_mps: ArrayLike, valid_step: ArrayLike) -> NDArray[np.float64]:
    """Running maximum of the speed since the first valid step, minus the speed; 0 before it."""
    v = np.asarray(speed_mps, dtype=float)
    valid = np.asarray(valid_step, dtype=bool)
    if v.shape != valid.shape:
        raise ValueError(f"speed_mps {v.shape} and valid_step {valid.shape} differ in shape")
    out = np.zeros_like(v)
    if valid.any():
        start = int(np.argmax(valid))
        out[start:] = np.maximum.accumulate(v[start:]) - v[start:]
    return out


def mean_deceleration_mps2(time_s: ArrayLike, accel_mps2: ArrayLike, window_s: float = 1.0) -> NDArray[np.float64]:
    """Minus the mean acceleration over the samples in ``(t - window_s, t]`` (fewer at the start)."""
    t = np.asarray(time_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    if t.shape != a.shape or t.ndim != 1:
        raise ValueError(f"time_s {t.shape} and accel_mps2 {a.shape} must be equal 1-D shapes")
    if not window_s > 0:
        raise ValueError(f"window_s must be positive, got {window_s}")
    cumulative = np.concatenate([[0.0], np.cumsum(a)])
    first = np.searchsorted(t, t - window_s, side="right")
    index = np.arange(t.size)
    return -(cumulative[index + 1] - cumulative[first]) / (index + 1 - first)


def score_from_rule(value: ArrayLike) -> NDArray[np.float64]:
    """The frame score of a rule value: the logistic function, monotone in the value."""
    return 1.0 / (1.0 + np.exp(-np.asarray(value, dtype=float)))


def rule_frame_scores(
    time_s: ArrayLike, speed_mps: ArrayLike, accel_mps2: ArrayLike, valid_step: ArrayLike
) -> dict[str, NDArray[np.float64]]:
    """Both rules' scores at every step of a trial (shape (T,) each), before any masking."""
    return {
        "rule_speed_drop": score_from_rule(speed_drop_mps(speed_mps, valid_step)),
        "rule_mean_decel_1s": score_from_rule(mean_deceleration_mps2(time_s, accel_mps2)),
    }


def always_warn_scores(n_steps: int) -> NDArray[np.float64]:
    """1 at every step."""
    return np.ones(int(n_steps))


def onset_scores(n_steps: int, onset_step: int | None) -> NDArray[np.float64]:
    """1 from ``onset_step`` on (indices into the same steps), 0 before; all 0 without an onset."""
    out = np.zeros(int(n_steps))
    if onset_step is not None:
        out[max(int(onset_step), 0) :] = 1.0
    return out


def extra_frame_scores(
    time_s: ArrayLike,
    speed_mps: ArrayLike,
    accel_mps2: ArrayLike,
    valid_step: ArrayLike,
    steps: ArrayLike,
    oracle: bool = False,
    onset_step: int | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Rules and ceilings of one trial at its scored ``steps`` (indices into the trial's steps).

    ``always_warn`` and both rules; with ``oracle``, also ``driver_reaction_oracle`` from
    ``onset_step`` (an index into the trial's steps; None: the driver never reacts).
    """
    index = np.asarray(steps, dtype=np.int64)
    n_all = np.asarray(time_s).shape[0]
    out = {name: score[index] for name, score in rule_frame_scores(time_s, speed_mps, accel_mps2, valid_step).items()}
    out[ALWAYS_WARN] = always_warn_scores(index.size)
    if oracle:
        out[ORACLE] = onset_scores(n_all, onset_step)[index]
    return out
