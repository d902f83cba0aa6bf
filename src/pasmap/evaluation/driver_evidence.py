"""Driver-evidence scores: how early and how surely a map says that someone is hidden.

The question a driving stack asks of people as sensors is not "how similar is the map to the
truth" but "is a pedestrian hidden there, and how early can we know?". These scores isolate what
the observed driver adds beyond the static map:

- **Pedestrian cells** are cells hidden from the ego (unknown in its standard grid) that no static
  obstacle or other vehicle covers in that frame: only a pedestrian can occupy them.
- **Pedestrian-cell AP/AUROC** rank the map's occupancy probability over those cells against the
  truth.
- **Frame detection**: a frame's score is the largest probability over its pedestrian cells; the
  frame is positive when a pedestrian occupies one of them.
- **Warning lead time**: a trial whose pedestrian is hidden at some scored step and later seen by
  the ego's lidar (``t_lidar``, the first step a beam returns from it after it was hidden) is warned
  at ``t_warn``, the first step at which the frame score reaches the warning threshold while the
  pedestrian is hidden; lead = ``t_lidar - t_warn`` [s], 0 when no warning comes before the lidar.
- **Warning threshold**: fixed on trials the model was not fitted on and that are not test trials
  (out-of-fold or validation trials), as the lowest value whose one-sided Clopper-Pearson upper
  bound of the share of trials without a hidden pedestrian that warn at any step is within the
  target (:mod:`pasmap.evaluation.warning_thresholds`). Rules and ceilings without a map
  (:mod:`pasmap.evaluation.warning_rules`) are scored the same way.
- **Paired differences** (method minus reference) with percentile bootstrap intervals over test
  trials, the same resampled trials for both methods.

Average precision follows scikit-learn's definition (``sum_n (R_n - R_{n-1}) P_n`` over distinct
thresholds, no interpolation) on scores binned in log-odds (:data:`LOGIT_BINS` bins over
``[-LOGIT_RANGE, LOGIT_RANGE]``, ties within a bin share a threshold), so that per-trial
histograms are enough: memory does not grow with the number of cells, and the bootstrap resamples
trials by adding their histograms. Pure functions on arrays.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from pasmap.evaluation.histograms import auroc_from_histograms, average_precision_from_histograms
from pasmap.evaluation.warning_thresholds import (
    DEFAULT_CONFIDENCE,
    ThresholdChoice,
    threshold_with_upper_bound,
)

__all__ = [
    "LOGIT_BINS",
    "LOGIT_RANGE",
    "TrialEvidence",
    "auroc_from_histograms",
    "average_precision_from_histograms",
    "bin_scores",
    "calibrate_threshold_choices",
    "calibrate_thresholds",
    "calibration_negatives",
    "choice_record",
    "compact_histogram",
    "dense_histogram",
    "eligible_for_lead_time",
    "frame_labels",
    "frame_scores",
    "lead_time_s",
    "lead_time_curve",
    "pedestrian_cells",
    "score_histograms",
    "threshold_rule",
    "trial_evidence",
    "warning_threshold",
]

#: Number of log-odds bins of the score histograms.
LOGIT_BINS = 1000
#: Scores are binned on log-odds in [-LOGIT_RANGE, LOGIT_RANGE] (probabilities 4.5e-5 .. 0.99995);
#: scores beyond fall into the end bins.
LOGIT_RANGE = 10.0


def pedestrian_cells(hidden: ArrayLike, covered: ArrayLike) -> NDArray[np.bool_]:
    """Cells hidden from the ego that no static obstacle or vehicle covers: shape as inputs."""
    return np.asarray(hidden, dtype=bool) & ~np.asarray(covered, dtype=bool)


def frame_scores(probability: ArrayLike, cells: ArrayLike) -> NDArray[np.float64]:
    """Largest probability over each frame's pedestrian cells, shape (T,); 0 for a frame with none.

    Parameters
    ----------
    probability : array_like of shape (T, rows, cols)
    cells : array_like of shape (T, rows, cols), bool
        Pedestrian cells (:func:`pedestrian_cells`).
    """
    p = np.asarray(probability, dtype=float)
    return np.where(np.asarray(cells, dtype=bool), p, 0.0).max(axis=(1, 2))


def frame_labels(truth: ArrayLike, cells: ArrayLike) -> NDArray[np.bool_]:
    """Whether a pedestrian occupies one of the frame's pedestrian cells, shape (T,)."""
    return (np.asarray(truth, dtype=bool) & np.asarray(cells, dtype=bool)).any(axis=(1, 2))


def bin_scores(probability: ArrayLike) -> NDArray[np.int64]:
    """Histogram bin of each probability: equal bins in log-odds, monotone in the probability."""
    p = np.clip(np.asarray(probability, dtype=float), 1e-300, 1.0)
    with np.errstate(divide="ignore"):
        logit = np.log(p) - np.log1p(-np.minimum(p, 1.0 - 1e-16))
    scaled = (logit + LOGIT_RANGE) * (LOGIT_BINS / (2.0 * LOGIT_RANGE))
    return np.clip(np.floor(scaled), 0, LOGIT_BINS - 1).astype(np.int64)


def score_histograms(probability: ArrayLike, label: ArrayLike) -> NDArray[np.int64]:
    """Counts of negatives (row 0) and positives (row 1) per score bin, shape (2, LOGIT_BINS)."""
    bins = bin_scores(np.asarray(probability).ravel())
    y = np.asarray(label, dtype=bool).ravel()
    out = np.zeros((2, LOGIT_BINS), dtype=np.int64)
    out[0] = np.bincount(bins[~y], minlength=LOGIT_BINS)
    out[1] = np.bincount(bins[y], minlength=LOGIT_BINS)
    return out


@dataclass(frozen=True)
class TrialEvidence:
    """What one test trial contributes to the driver-evidence scores (small: O(steps + bins)).

    Attributes
    ----------
    episode_id, group : str
    time_s : ndarray of shape (T,)
        Times of the scored steps [s].
    frame_positive : ndarray of shape (T,), bool
        A pedestrian occupies a pedestrian cell.
    pedestrian_hidden : ndarray of shape (T,), bool
        The followed pedestrian occupies a pedestrian cell and no lidar beam returns from it.
    pedestrian_seen : ndarray of shape (T,), bool
        A lidar beam returns from the followed pedestrian.
    frame_score : dict of str to ndarray of shape (T,)
        Per method, :func:`frame_scores`.
    cell_histograms : dict of str to (2, LOGIT_BINS) counts
        Per method, :func:`score_histograms` of the trial's pedestrian cells, dense or
        :func:`compact_histogram` (sparse; what :func:`trial_evidence` stores).
    """

    episode_id: str
    group: str
    time_s: NDArray[np.float64]
    frame_positive: NDArray[np.bool_]
    pedestrian_hidden: NDArray[np.bool_]
    pedestrian_seen: NDArray[np.bool_]
    frame_score: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)
    cell_histograms: Mapping[str, Any] = field(default_factory=dict)

    @cached_property
    def t_lidar(self) -> int | None:
        """:func:`eligible_for_lead_time` of this trial (computed once: every method reuses it)."""
        return eligible_for_lead_time(self.pedestrian_hidden, self.pedestrian_seen)

    @property
    def seen_before_hidden(self) -> bool:
        """The lidar saw the followed pedestrian before it was first hidden (its lead is to a re-sighting)."""
        hidden = np.flatnonzero(self.pedestrian_hidden)
        return bool(hidden.size and self.pedestrian_seen[: hidden[0]].any())

    @property
    def has_hidden_pedestrian(self) -> bool:
        """Some scored frame is positive (the trial is not one "without a pedestrian")."""
        return bool(self.frame_positive.any())


def trial_evidence(
    episode_id: str,
    group: str,
    time_s: ArrayLike,
    truth: ArrayLike,
    hidden: ArrayLike,
    covered: ArrayLike,
    pedestrian_hidden_each: ArrayLike,
    pedestrian_seen_each: ArrayLike,
    probabilities: Mapping[str, NDArray[np.float64]],
    extra_scores: Mapping[str, ArrayLike] | None = None,
    cell_histograms: bool = True,
) -> TrialEvidence:
    """The driver-evidence record of one trial from its scored frames.

    Parameters
    ----------
    episode_id, group : str
    time_s : array_like of shape (T,)
    truth, hidden, covered : array_like of shape (T, rows, cols), bool
        Ground truth, cells hidden from the ego, cells no pedestrian can be in (static obstacles,
        vehicles, cells without ground truth).
    pedestrian_hidden_each, pedestrian_seen_each : array_like of shape (T, D), bool
        Per pedestrian: it occupies a pedestrian cell unseen; a lidar beam returns from it.
    probabilities : mapping of str to ndarray of shape (T, rows, cols)
        Each method's occupancy probabilities.
    extra_scores : mapping of str to array_like of shape (T,), optional
        Frame scores of warnings that have no map (rules and ceilings,
        :mod:`pasmap.evaluation.warning_rules`); set to 0 in frames without a pedestrian cell, as a
        map's frame score is. They have no pedestrian-cell histograms.
    cell_histograms : bool
        Keep the pedestrian-cell histograms (the ranking scores need them); a record that only
        calibrates warning thresholds needs the frame scores alone, and is kept smaller without.

    Notes
    -----
    The lead time follows one pedestrian: among those hidden at some step and later seen, the one
    the lidar sees first (else the first one hidden). With one pedestrian (the simulator) that is
    simply the pedestrian.
    """
    y = np.asarray(truth, dtype=bool)
    cells = pedestrian_cells(hidden, covered)
    positive = frame_labels(y, cells)
    hidden_each = np.asarray(pedestrian_hidden_each, dtype=bool).reshape(y.shape[0], -1)
    seen_each = np.asarray(pedestrian_seen_each, dtype=bool).reshape(y.shape[0], -1)
    chosen, best = None, None
    for j in range(hidden_each.shape[1]):
        t_lidar = eligible_for_lead_time(hidden_each[:, j], seen_each[:, j])
        if t_lidar is not None and (best is None or t_lidar < best):
            chosen, best = j, t_lidar
    if chosen is None:
        first = [
            int(np.argmax(hidden_each[:, j])) if hidden_each[:, j].any() else None for j in range(hidden_each.shape[1])
        ]
        candidates = [(f, j) for j, f in enumerate(first) if f is not None]
        chosen = min(candidates)[1] if candidates else None
    n = y.shape[0]
    has_cells = cells.any(axis=(1, 2))
    extra = {}
    for name, values in (extra_scores or {}).items():
        score = np.asarray(values, dtype=float)
        if score.shape != (n,):
            raise ValueError(f"extra score {name!r} has shape {score.shape}, expected ({n},)")
        extra[name] = np.where(has_cells, score, 0.0)
    ped_hidden = hidden_each[:, chosen] if chosen is not None else np.zeros(n, dtype=bool)
    ped_seen = seen_each[:, chosen] if chosen is not None else np.zeros(n, dtype=bool)
    return TrialEvidence(
        episode_id=episode_id,
        group=group,
        time_s=np.asarray(time_s, dtype=float),
        frame_positive=positive,
        pedestrian_hidden=ped_hidden.copy(),
        pedestrian_seen=ped_seen.copy(),
        frame_score={**{name: frame_scores(p, cells) for name, p in probabilities.items()}, **extra},
        cell_histograms={
            name: compact_histogram(score_histograms(p[cells], y[cells])) for name, p in probabilities.items()
        }
        if cell_histograms
        else {},
    )


def compact_histogram(histogram: ArrayLike) -> sparse.csr_array:
    """A (2, n_bins) count histogram stored sparsely (a trial fills few bins): constant-size records."""
    return sparse.csr_array(np.asarray(histogram, dtype=np.int32))


def dense_histogram(histogram: ArrayLike | sparse.sparray) -> NDArray[np.int64]:
    """The (2, n_bins) counts of a dense or :func:`compact_histogram` histogram."""
    if sparse.issparse(histogram):
        return np.asarray(histogram.toarray(), dtype=np.int64)  # type: ignore[union-attr]
    return np.asarray(histogram, dtype=np.int64)


def eligible_for_lead_time(pedestrian_hidden: ArrayLike, pedestrian_seen: ArrayLike) -> int | None:
    """``t_lidar``: first step the lidar sees a pedestrian after one was hidden; None if never."""
    hidden = np.asarray(pedestrian_hidden, dtype=bool)
    seen = np.asarray(pedestrian_seen, dtype=bool)
    hidden_steps = np.flatnonzero(hidden)
    if hidden_steps.size == 0:
        return None
    later = np.flatnonzero(seen[hidden_steps[0] + 1 :])
    return None if later.size == 0 else int(hidden_steps[0] + 1 + later[0])


def lead_time_s(
    time_s: ArrayLike, score: ArrayLike, pedestrian_hidden: ArrayLike, t_lidar: int, threshold: float
) -> float:
    """Seconds from the first warning while the pedestrian is hidden to the lidar's first sight.

    0 when no warning comes before ``t_lidar``.
    """
    t = np.asarray(time_s, dtype=float)
    warn = (np.asarray(score, dtype=float) >= threshold) & np.asarray(pedestrian_hidden, dtype=bool)
    warned = np.flatnonzero(warn[:t_lidar])
    return 0.0 if warned.size == 0 else float(t[t_lidar] - t[warned[0]])


def warning_threshold(negative_trial_max_scores: ArrayLike, max_false_share: float = 0.1) -> float:
    """Lowest threshold at which at most ``max_false_share`` of the negative trials warn.

    A trial warns when its largest frame score reaches the threshold. With n negative trials,
    at most floor(share * n) may warn: the threshold is the next float above the
    (floor(share * n) + 1)-th largest maximum (so that trial stays silent). Without negatives it
    is 0 (every frame warns: nothing bounds false warnings).
    """
    if not 0 <= max_false_share < 1:
        raise ValueError(f"max_false_share must lie in [0, 1), got {max_false_share}")
    maxima = np.sort(np.asarray(negative_trial_max_scores, dtype=float))[::-1]
    if maxima.size == 0:
        return 0.0
    allowed = int(np.floor(max_false_share * maxima.size + 1e-9))
    if allowed >= maxima.size:
        return 0.0
    return float(np.nextafter(maxima[allowed], np.inf))


def _max_score(trial: TrialEvidence, method: str) -> float:
    s = trial.frame_score[method]
    return float(s.max()) if s.size else 0.0


def threshold_rule(trials: Sequence[TrialEvidence]) -> str:
    """ "trials" when some calibration trial has no hidden pedestrian, else "frames" (see below)."""
    return "trials" if any(not t.has_hidden_pedestrian for t in trials) else "frames"


def calibration_negatives(trials: Sequence[TrialEvidence], method: str) -> NDArray[np.float64]:
    """The calibration negatives' scores of ``method`` under :func:`threshold_rule`.

    Each trial without a hidden pedestrian gives its largest frame score; where every trial has
    one, each frame without a hidden pedestrian gives its score.
    """
    if threshold_rule(trials) == "trials":
        return np.array([_max_score(t, method) for t in trials if not t.has_hidden_pedestrian], dtype=float)
    return np.concatenate([t.frame_score[method][~t.frame_positive] for t in trials]) if trials else np.zeros(0)


def calibrate_threshold_choices(
    trials: Sequence[TrialEvidence],
    methods: Sequence[str],
    max_false_share: float = 0.1,
    confidence: float = DEFAULT_CONFIDENCE,
) -> dict[str, ThresholdChoice]:
    """Per method, :func:`~pasmap.evaluation.warning_thresholds.threshold_with_upper_bound` on
    :func:`calibration_negatives` (the upper confidence bound of the share, not its estimate)."""
    return {
        m: threshold_with_upper_bound(calibration_negatives(trials, m), max_false_share, confidence) for m in methods
    }


def calibrate_thresholds(
    trials: Sequence[TrialEvidence],
    methods: Sequence[str],
    max_false_share: float = 0.1,
    confidence: float = DEFAULT_CONFIDENCE,
) -> dict[str, float]:
    """Warning threshold of each method from calibration (out-of-fold or validation) trials.

    The lowest threshold at which the one-sided ``confidence`` Clopper-Pearson upper bound of the
    share of trials without a hidden pedestrian that warn at any step is at most
    ``max_false_share``. Where every calibration trial has a hidden pedestrian at some step (real
    interactions: DUT), the same rule is applied to frames instead (:func:`threshold_rule` says
    which was used). See :func:`calibrate_threshold_choices` for the counts behind each.
    """
    return {
        m: c.threshold for m, c in calibrate_threshold_choices(trials, methods, max_false_share, confidence).items()
    }


def choice_record(choice: ThresholdChoice) -> dict[str, float | int | bool]:
    """What a :class:`ThresholdChoice` promises, as JSON numbers."""
    return {
        "threshold": choice.threshold,
        "n_negatives": choice.n_negatives,
        "n_warned": choice.n_warned,
        "upper_bound": choice.upper_bound,
        "bound_met": choice.bound_met,
    }


def _trial_lead(trial: TrialEvidence, method: str, threshold: float) -> float | None:
    t_lidar = trial.t_lidar
    if t_lidar is None:
        return None
    return lead_time_s(trial.time_s, trial.frame_score[method], trial.pedestrian_hidden, t_lidar, threshold)


def lead_time_curve(
    trials: Sequence[TrialEvidence], method: str, thresholds: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean lead time [s] over eligible trials and false-warning share for each threshold."""
    th = np.asarray(thresholds, dtype=float)
    negatives = np.array([_max_score(t, method) for t in trials if not t.has_hidden_pedestrian])
    leads = np.zeros(th.size)
    # Each eligible trial's score is read once (a stored record reads it from its file).
    eligible = [(t, lidar, t.frame_score[method]) for t in trials if (lidar := t.t_lidar) is not None]
    for i, value in enumerate(th):
        values = [
            lead_time_s(t.time_s, score, t.pedestrian_hidden, lidar, float(value)) or 0.0
            for t, lidar, score in eligible
        ]
        leads[i] = float(np.mean(values)) if values else np.nan
    false = (negatives[None, :] >= th[:, None]).mean(axis=1) if negatives.size else np.full(th.size, np.nan)
    return leads, false
