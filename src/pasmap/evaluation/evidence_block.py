"""The ``driver_evidence`` block of a results table: every method scored on the same test trials.

Frame AP and AUROC, pedestrian-cell AP and AUROC, warning lead time and the false-warning share at
each method's calibrated threshold, the share of the oracle's lead, and paired differences to a
reference with percentile bootstrap intervals over test trials (the same resamples for every
method). The per-trial records and their scores are :mod:`pasmap.evaluation.driver_evidence`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from pasmap.evaluation.bootstrap import multinomial_counts, percentile_interval
from pasmap.evaluation.driver_evidence import (
    LOGIT_BINS,
    TrialEvidence,
    _max_score,
    _trial_lead,
    bin_scores,
    dense_histogram,
)
from pasmap.evaluation.histograms import auroc_from_histograms, average_precision_from_histograms
from pasmap.evaluation.warning_rules import CEILING_THRESHOLD, CEILINGS, ORACLE, RULES
from pasmap.evaluation.warning_thresholds import clopper_pearson_interval

__all__ = ["driver_evidence_block"]


#: Random stream of the driver-evidence bootstrap (:mod:`pasmap.evaluation.bootstrap`).
_BOOTSTRAP_STREAM = 7001


def _interval(estimate: float, samples: NDArray[np.float64]) -> list[float]:
    if not np.isfinite(estimate):
        return [float(estimate), float("nan"), float("nan")]
    return [float(estimate), *percentile_interval(samples)]


#: Bootstrap resamples whose summed histograms are held at once (bounds the (chunk, 2, bins) arrays).
_RESAMPLES_AT_ONCE = 100


def _stacked(
    columns: Sequence[NDArray[np.integer[Any]]], counts: Sequence[NDArray[np.integer[Any]]]
) -> sparse.csr_array:
    """Per-trial histograms as the rows of one sparse (n, 2 * LOGIT_BINS) count matrix, from each
    row's flat bin indices (``label * LOGIT_BINS + bin``, increasing and distinct) and counts."""
    sizes = np.array([c.size for c in columns], dtype=np.int64)
    # int32 row pointers where they fit, as the indices are: SciPy keeps one index type for both
    # and would otherwise copy the indices to int64.
    indptr = np.zeros(len(columns) + 1, dtype=np.int32 if sizes.sum() < np.iinfo(np.int32).max else np.int64)
    np.cumsum(sizes, out=indptr[1:])
    indices = np.concatenate([np.zeros(0, dtype=np.int32), *columns], dtype=np.int32)
    data = np.concatenate([np.zeros(0, dtype=np.int32), *counts], dtype=np.int32)
    return sparse.csr_array((data, indices, indptr), shape=(len(columns), 2 * LOGIT_BINS))


def _cell_histograms(trials: Sequence[TrialEvidence], method: str) -> sparse.csr_array | None:
    """Per-trial pedestrian-cell histograms of ``method``, a sparse (n, 2 * LOGIT_BINS) matrix;
    None without."""
    if not trials or any(method not in t.cell_histograms for t in trials):
        return None
    columns, counts = [], []
    for t in trials:  # each trial's filled bins kept as int32 (the matrix's own type), no wider copy
        flat = dense_histogram(t.cell_histograms[method]).ravel()
        nonzero = np.flatnonzero(flat)
        columns.append(nonzero.astype(np.int32))
        counts.append(flat[nonzero].astype(np.int32))
    return _stacked(columns, counts)


def _frame_histograms(trials: Sequence[TrialEvidence], method: str) -> sparse.csr_array:
    """Per-trial :func:`score_histograms` of ``method``'s frame scores, a sparse (n, 2 * LOGIT_BINS) matrix."""
    columns, counts = [], []
    for t in trials:
        flat = np.asarray(t.frame_positive, dtype=np.int64).ravel() * LOGIT_BINS + bin_scores(t.frame_score[method])
        values, repeats = np.unique(flat, return_counts=True)
        columns.append(values.astype(np.int32))
        counts.append(repeats.astype(np.int32))
    return _stacked(columns, counts)


def _resampled(weights: NDArray[np.float64], histograms: sparse.csr_array) -> NDArray[np.float64]:
    """``weights @ histograms`` as a C-ordered (n_boot, 2, LOGIT_BINS) array: each resample's
    summed histogram. Exact in any order of summation (integer counts times integer weights, far
    below 2**53), so the same numbers as the dense product."""
    return np.ascontiguousarray((histograms.T @ weights.T).T).reshape(-1, 2, LOGIT_BINS)


def _resampled_ap(weights: NDArray[np.integer[Any]], histograms: sparse.csr_array) -> NDArray[np.float64]:
    """:func:`average_precision_from_histograms` of every resample's summed histogram, shape
    (n_boot,), :data:`_RESAMPLES_AT_ONCE` resamples at a time (each resample's AP is computed
    alone, so the chunks give the numbers of one call on all of them)."""
    out = np.empty(weights.shape[0])
    for start in range(0, weights.shape[0], _RESAMPLES_AT_ONCE):
        part = slice(start, start + _RESAMPLES_AT_ONCE)
        out[part] = average_precision_from_histograms(_resampled(weights[part].astype(np.float64), histograms))
    return out


def _weighted_sums(weights: NDArray[np.integer[Any]], values: NDArray[np.float64]) -> NDArray[np.float64]:
    """``weights @ values`` in ``float64``, :data:`_RESAMPLES_AT_ONCE` resamples at a time: each
    resample's sum is one row's dot product, computed alike whatever the rows beside it."""
    return np.concatenate(
        [np.zeros(0)]
        + [
            weights[start : start + _RESAMPLES_AT_ONCE].astype(np.float64) @ values
            for start in range(0, weights.shape[0], _RESAMPLES_AT_ONCE)
        ]
    )


def _count_type(n: int) -> type[np.unsignedinteger[Any]] | type[np.float64]:
    """The narrowest type that holds a resample's counts of ``n`` trials exactly (none exceeds n)."""
    return np.uint16 if n <= np.iinfo(np.uint16).max else np.float64  # type: ignore[return-value]


def _total(histograms: sparse.csr_array) -> NDArray[np.int64]:
    """The trials' summed histogram, shape (2, LOGIT_BINS), int64 (exact)."""
    total = np.zeros(2 * LOGIT_BINS, dtype=np.int64)
    np.add.at(total, histograms.indices, histograms.data.astype(np.int64))
    return total.reshape(2, LOGIT_BINS)


def driver_evidence_block(
    trials: Sequence[TrialEvidence],
    methods: Sequence[str],
    reference: str,
    thresholds: Mapping[str, float | Mapping[str, float]],
    n_boot: int = 1000,
    seed: int = 0,
    max_false_share: float = 0.1,
) -> dict[str, object]:
    """The ``driver_evidence`` block of a results table, from test trials.

    Parameters
    ----------
    trials : sequence of TrialEvidence
        Test trials, each with scores of every method.
    methods : sequence of str
        Methods to report (the reference among them); rules and ceilings
        (:mod:`pasmap.evaluation.warning_rules`) too. A method without pedestrian-cell histograms
        has NaN cell scores; a ceiling (``always_warn``, ``driver_reaction_oracle``) needs no
        threshold (its 0/1 score warns at 0.5).
    reference : str
        The method every other one is compared with (the distance-only calibrated model).
    thresholds : mapping of str to float, or to a mapping of group to float
        Warning threshold of each method, fixed without the test trials; per trial group where
        each group was scored by its own model (leave one subject out). The reported
        ``warning_threshold`` is then the mean over groups.
    n_boot : int
        Bootstrap resamples of test trials.
    seed : int
        Seeds the resampling (the same resampled trials for every method).
    max_false_share : float
        The false-warning target the thresholds were fixed for (reported beside the test share).

    Returns
    -------
    dict
        ``{"reference", "methods": {m: {...}}, "paired_vs_reference": {m: {...}}, "n_test_trials",
        "n_trials_with_hidden_pedestrian", "n_trials_without", "n_lead_time_trials",
        "n_lead_time_trials_seen_before_hidden", "false_warning_rule", "false_warning_target",
        "n_bootstrap"}``. The false-warning share counts trials without a hidden pedestrian that
        warn (rule "trials") or, where every test trial has one, frames without one that warn
        (rule "frames"); with a 95% Clopper-Pearson interval.
    """
    if reference not in methods:
        raise ValueError(f"reference {reference!r} is not among the methods {list(methods)}")
    n = len(trials)
    weights = multinomial_counts(n, n_boot, seed, _BOOTSTRAP_STREAM, _count_type(n))  # a quarter of float64
    negative = np.array([not t.has_hidden_pedestrian for t in trials], dtype=bool)
    eligible = np.array([t.t_lidar is not None for t in trials], dtype=bool)
    seen_first = np.array([t.seen_before_hidden for t in trials], dtype=bool) & eligible
    rule = "trials" if negative.any() or not n else "frames"
    eligible_per_resample = _weighted_sums(weights, eligible.astype(float))  # the same for every method
    per_method: dict[str, dict[str, Any]] = {}
    boot: dict[str, dict[str, NDArray[np.float64]]] = {}
    point: dict[str, dict[str, float]] = {}
    for method in methods:
        given = CEILING_THRESHOLD if method in CEILINGS and method not in thresholds else thresholds[method]
        per_group = dict(given) if isinstance(given, Mapping) else None
        threshold = float(np.mean(list(per_group.values()))) if per_group else float(given)  # type: ignore[arg-type]

        def threshold_of(trial: TrialEvidence, per_group=per_group, threshold=threshold) -> float:
            return float(per_group[trial.group]) if per_group else threshold

        cells = _cell_histograms(trials, method)
        frames = _frame_histograms(trials, method)
        frame_total = _total(frames) if n else np.zeros((2, LOGIT_BINS))
        leads = np.array(
            [
                (_trial_lead(t, method, threshold_of(t)) or 0.0) if e else 0.0
                for t, e in zip(trials, eligible, strict=True)
            ],
            dtype=float,
        )
        warned_before = (leads > 0) & eligible
        if rule == "trials":
            flagged = np.array([_max_score(t, method) >= threshold_of(t) for t in trials], dtype=bool) & negative
            n_false, n_neg = int(flagged.sum()), int(negative.sum())
        else:
            n_false = sum(
                int(np.count_nonzero(t.frame_score[method][~t.frame_positive] >= threshold_of(t))) for t in trials
            )
            n_neg = sum(int(np.count_nonzero(~t.frame_positive)) for t in trials)
        eligible_leads = leads[eligible]
        direct = leads[eligible & ~seen_first]
        if cells is None:
            cell_ap = cell_auroc = float("nan")
        else:
            cell_total = _total(cells)
            cell_ap = float(average_precision_from_histograms(cell_total))
            cell_auroc = float(auroc_from_histograms(cell_total))
        point[method] = {
            "pedestrian_cell_ap": cell_ap,
            "frame_ap": float(average_precision_from_histograms(frame_total)),
            "lead_time_s_mean": float(eligible_leads.mean()) if eligible_leads.size else float("nan"),
        }
        share = n_false / n_neg if n_neg else float("nan")
        per_method[method] = {
            "pedestrian_cell_auroc": cell_auroc,
            "pedestrian_cell_ap": cell_ap,
            "frame_auroc": float(auroc_from_histograms(frame_total)),
            "frame_ap": point[method]["frame_ap"],
            "lead_time_s_mean": point[method]["lead_time_s_mean"],
            "lead_time_s_median": float(np.median(eligible_leads)) if eligible_leads.size else float("nan"),
            "lead_time_s_mean_not_seen_before_hidden": float(direct.mean()) if direct.size else float("nan"),
            "warned_before_lidar_share": float(warned_before[eligible].mean()) if eligible.any() else float("nan"),
            "false_warning_trial_share": float(share) if rule == "trials" else float("nan"),
            "false_warning_share": float(share),
            "false_warning_share_ci95": list(clopper_pearson_interval(n_false, n_neg)),
            "n_false_warnings": n_false,
            "warning_threshold": threshold,
        }
        with np.errstate(invalid="ignore", divide="ignore"):
            boot[method] = {
                "pedestrian_cell_ap": (_resampled_ap(weights, cells) if cells is not None else np.full(n_boot, np.nan)),
                "frame_ap": _resampled_ap(weights, frames),
                "lead_time_s_mean": _weighted_sums(weights, leads * eligible) / eligible_per_resample,
            }
    oracle = per_method.get(ORACLE, {}).get("lead_time_s_mean")
    for method in methods:
        lead = per_method[method]["lead_time_s_mean"]
        per_method[method]["lead_share_of_oracle"] = (
            float(lead / oracle) if oracle is not None and oracle > 0 and np.isfinite(lead) else float("nan")
        )
    paired: dict[str, dict[str, list[float]]] = {}
    for method in methods:
        if method == reference:
            continue
        paired[method] = {
            key: _interval(point[method][key] - point[reference][key], boot[method][key] - boot[reference][key])
            for key in ("pedestrian_cell_ap", "frame_ap", "lead_time_s_mean")
        }
    rules = [m for m in RULES if m in per_method]
    against_rule: dict[str, Any] = {}
    if rules:
        # The stronger rule on these very trials: the harder comparison for every method.
        best_rule = max(rules, key=lambda m: (np.nan_to_num(per_method[m]["lead_time_s_mean"], nan=-1.0), m))
        against_rule = {
            "rule": best_rule,
            "methods": {
                m: {
                    key: _interval(point[m][key] - point[best_rule][key], boot[m][key] - boot[best_rule][key])
                    for key in ("frame_ap", "lead_time_s_mean")
                }
                for m in methods
                if m != best_rule and m not in RULES and m not in CEILINGS
            },
        }
    return {
        "reference": reference,
        "methods": per_method,
        "paired_vs_reference": paired,
        "paired_vs_best_rule": against_rule,
        "n_test_trials": n,
        "n_trials_with_hidden_pedestrian": int((~negative).sum()),
        "n_trials_without": int(negative.sum()),
        "n_lead_time_trials": int(eligible.sum()),
        "n_lead_time_trials_seen_before_hidden": int(seen_first.sum()),
        "false_warning_rule": rule,
        "false_warning_target": float(max_false_share),
        "n_false_warning_negatives": (
            int(negative.sum()) if rule == "trials" else sum(int(np.count_nonzero(~t.frame_positive)) for t in trials)
        ),
        "n_bootstrap": int(n_boot),
    }
