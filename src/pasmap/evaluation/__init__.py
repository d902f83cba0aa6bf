"""Scoring of imputed maps: map scores (:mod:`.maps`) and driver-evidence scores (:mod:`.driver_evidence`)."""

from pasmap.evaluation.maps import (
    HistogramAuroc,
    TrialScores,
    key_step_indices,
    normalised_time_curve,
    summarise_psi,
)

__all__ = ["HistogramAuroc", "TrialScores", "key_step_indices", "normalised_time_curve", "summarise_psi"]
