"""Scoring of simulated trials, trial by trial: shared by the occupancy and online studies and ``pasmap replay``.

Each trial gives a small record (psi per frame and method, which frames pay psi's empty-class
penalty, and its driver-evidence record) and a few histograms that are summed right away, so that
the memory of a run does not grow with the number of test trials: only O(steps) numbers per trial
are kept. Workers score chunks of trials and return chunk sums of the histograms.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pasmap.evaluation import HistogramAuroc
from pasmap.evaluation.driver_evidence import (
    TrialEvidence,
    frame_labels,
    frame_scores,
    trial_evidence,
)
from pasmap.evaluation.warning_rules import extra_frame_scores
from pasmap.imputation import PeopleAsSensors
from pasmap.lidar import CellState
from pasmap.metrics import image_similarity_batch
from pasmap.pipeline import EpisodeFrames, MappingConfig
from pasmap.posteriors import posteriors

__all__ = ["HistogramSums", "TrialResult", "evidence_of_frames", "rule_scores_of_frames", "score_frames"]

#: Histogram kinds summed over trials: all hidden cells, hidden cells off the static map, frames.
HISTOGRAM_KINDS = ("hidden", "pedestrian", "detection")


@dataclass
class HistogramSums:
    """Sums over trials of the cell-ranking histograms (constant memory)."""

    auroc: dict[str, dict[str, HistogramAuroc]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)

    def add(self, other: HistogramSums) -> None:
        """Add another sum into this one."""
        for kind, by_method in other.auroc.items():
            mine = self.auroc.setdefault(kind, {})
            for name, hist in by_method.items():
                if name not in mine:
                    mine[name] = HistogramAuroc(hist.n_bins)
                target = mine[name]
                target.positive += hist.positive
                target.negative += hist.negative
                target.brier_sum += hist.brier_sum
                target.count += hist.count
        for key, value in other.counts.items():
            self.counts[key] = self.counts.get(key, 0) + value

    def update(self, kind: str, name: str, probability: NDArray[np.float64], label: NDArray[np.bool_]) -> None:
        """Add labelled cells of one method."""
        self.auroc.setdefault(kind, {}).setdefault(name, HistogramAuroc()).update(probability, label)


@dataclass(frozen=True)
class TrialResult:
    """What one test trial keeps after scoring (small).

    Attributes
    ----------
    episode_id, group, behaviour : str
    tau : ndarray of shape (T,)
        Normalised time of the scored steps in [0, 1].
    psi : dict of str to ndarray of shape (T,)
        Image similarity per method.
    empty_penalty : dict of str to ndarray of shape (T,), bool
        Frames where the method's thresholded map has no occupied cell while the truth has some
        (psi then adds its fixed penalty).
    evidence : TrialEvidence
        Driver-evidence record of the split-by-trial models.
    loso_evidence : TrialEvidence or None
        The same for the leave-one-subject-out models (fitted without this trial's subject).
    """

    episode_id: str
    group: str
    behaviour: str
    tau: NDArray[np.float64]
    psi: Mapping[str, NDArray[np.float64]]
    empty_penalty: Mapping[str, NDArray[np.bool_]]
    evidence: TrialEvidence
    loso_evidence: TrialEvidence | None = None


def _probabilities(
    frames: EpisodeFrames, steps: NDArray[np.int64], models: Mapping[str, PeopleAsSensors], mapping: MappingConfig
) -> dict[str, NDArray[np.float64]]:
    states = frames.cell_states[steps]
    out = {"standard_grid": frames.standard_grid(mapping.inverse_sensor_model)[steps]}
    rows = {}  # feature set -> its rows at the scored steps (variants share them)

    def features(feature_set: str) -> NDArray[np.float64]:
        if feature_set not in rows:
            rows[feature_set] = frames.model_features(feature_set)[steps]
        return rows[feature_set]

    return {**out, **posteriors(models, features, states, mapping.inverse_sensor_model)}


def rule_scores_of_frames(
    frames: EpisodeFrames, oracle: bool = False, onset_step: int | None = None
) -> dict[str, NDArray[np.float64]]:
    """Rules and ceilings of a mapped trial at its scored steps (:func:`extra_frame_scores`)."""
    return extra_frame_scores(
        frames.time_s,
        frames.speed_mps,
        frames.accel_mps2,
        frames.valid_step,
        np.flatnonzero(frames.valid_step),
        oracle,
        onset_step,
    )


def evidence_of_frames(
    frames: EpisodeFrames,
    models: Mapping[str, PeopleAsSensors],
    mapping: MappingConfig,
    probabilities: dict[str, NDArray[np.float64]] | None = None,
    oracle: bool = False,
    onset_step: int | None = None,
) -> TrialEvidence:
    """The driver-evidence record of one mapped trial under ``models`` (and the standard grid).

    With the rules and ceilings of :mod:`pasmap.evaluation.warning_rules` (the reaction oracle
    with ``oracle``, from ``onset_step``).
    """
    steps = np.flatnonzero(frames.valid_step)
    if probabilities is None:
        probabilities = _probabilities(frames, steps, models, mapping)
    return trial_evidence(
        frames.episode_id,
        frames.group,
        frames.time_s[steps],
        frames.truth[steps],
        frames.cell_states[steps] == CellState.UNKNOWN,
        frames.vehicle_cells[steps],
        frames.pedestrian_hidden_each[steps],
        frames.pedestrian_seen_each[steps],
        probabilities,
        rule_scores_of_frames(frames, oracle, onset_step),
    )


def score_frames(
    frames: EpisodeFrames,
    behaviour: str,
    models: Mapping[str, PeopleAsSensors],
    mapping: MappingConfig,
    threshold: float,
    thresholds: Mapping[str, float] | None = None,
    loso_models: Mapping[str, PeopleAsSensors] | None = None,
    sums: HistogramSums | None = None,
    oracle: bool = False,
    onset_step: int | None = None,
) -> TrialResult:
    """psi, empty-penalty frames and driver evidence of one trial; cell histograms go into ``sums``.

    ``thresholds`` gives a model its own decision threshold for psi (default ``threshold``);
    ``oracle`` and ``onset_step`` add the driver-reaction oracle to the evidence.
    """
    thresholds = thresholds or {}
    steps = np.flatnonzero(frames.valid_step)
    truth = frames.truth[steps]
    hidden = frames.cell_states[steps] == CellState.UNKNOWN
    # Hidden cells off the static map: only a pedestrian can occupy them.
    dynamic = hidden & ~frames.vehicle_cells[steps]
    probabilities = _probabilities(frames, steps, models, mapping)
    truth_has_occupied = truth.any(axis=(1, 2))
    psi: dict[str, NDArray[np.float64]] = {}
    empty: dict[str, NDArray[np.bool_]] = {}
    for name, prob in probabilities.items():
        occupied = prob >= thresholds.get(name, threshold)
        psi[name] = image_similarity_batch(occupied, truth)
        empty[name] = np.asarray(truth_has_occupied & ~occupied.any(axis=(1, 2)), dtype=bool)
        if sums is not None:
            sums.update("hidden", name, prob[hidden], truth[hidden])
            sums.update("pedestrian", name, prob[dynamic], truth[dynamic])
            has_dynamic = dynamic.any(axis=(1, 2))
            sums.update(
                "detection", name, frame_scores(prob, dynamic)[has_dynamic], frame_labels(truth, dynamic)[has_dynamic]
            )
    if sums is not None:
        for key, value in (
            ("n_hidden", hidden.sum()),
            ("n_hidden_occupied", (hidden & truth).sum()),
            ("n_hidden_dynamic", dynamic.sum()),
            ("n_maps", steps.size),
        ):
            sums.counts[key] = sums.counts.get(key, 0) + int(value)
    evidence = evidence_of_frames(frames, models, mapping, probabilities, oracle, onset_step)
    loso = None
    if loso_models is not None:
        loso = evidence_of_frames(frames, loso_models, mapping, oracle=oracle, onset_step=onset_step)
    span = max(int(steps[-1] - steps[0]), 1)
    return TrialResult(
        episode_id=frames.episode_id,
        group=frames.group,
        behaviour=behaviour,
        tau=(steps - steps[0]) / span,
        psi=psi,
        empty_penalty=empty,
        evidence=evidence,
        loso_evidence=loso,
    )
