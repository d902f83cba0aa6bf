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

from pasmap.evaluation.bootstrap import multinomial_counts, percentile_interval
from pasmap.evaluation.driver_evidence import (
    LOGIT_BINS,
    TrialEvidence,
    _max_score,
    _trial_lead,
    dense_histogram,
    score_histograms,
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


def _cell_histograms(trials: Sequence[TrialEvidence], method: str) -> NDArray[np.int64] | None:
    """Per-trial pedestrian-cell histograms of ``method``, shape (n, 2 * LOGIT_BINS); None without."""
    if not trials or any(method not in t.cell_histograms for t in trials):
        return None
    return np.stack([dense_histogram(t.cell_histograms[method]) for t in trials]).reshape(len(trials), -1)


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
    weights = multinomial_counts(n, n_boot, seed, _BOOTSTRAP_STREAM)
    negative = np.array([not t.has_hidden_pedestrian for t in trials], dtype=bool)
    eligible = np.array([t.t_lidar is not None for t in trials], dtype=bool)
    seen_first = np.array([t.seen_before_hidden for t in trials], dtype=bool) & eligible
    rule = "trials" if negative.any() or not n else "frames"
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
        frames = (
            np.stack([score_histograms(t.frame_score[method], t.frame_positive) for t in trials]).reshape(n, -1)
            if n
            else np.zeros((0, 2 * LOGIT_BINS))
        )
        frame_total = frames.sum(axis=0).reshape(2, LOGIT_BINS)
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
            cell_total = cells.sum(axis=0).reshape(2, LOGIT_BINS)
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
                "pedestrian_cell_ap": (
                    average_precision_from_histograms((weights @ cells).reshape(-1, 2, LOGIT_BINS))
                    if cells is not None
                    else np.full(n_boot, np.nan)
                ),
                "frame_ap": average_precision_from_histograms((weights @ frames).reshape(-1, 2, LOGIT_BINS)),
                "lead_time_s_mean": (weights @ (leads * eligible)) / (weights @ eligible.astype(float)),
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
