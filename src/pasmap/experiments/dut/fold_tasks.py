"""The outer folds of every placement and split as tasks of the task engine, and their results reassembled.

Folds whose held-out interactions are the same (the same clip left out at every ego placement, and
a session that is a single clip) share one task, so that they share the encoders fitted on their
training interactions (:class:`~pasmap.experiments.dut.folds.FoldCache`: the driver's features do
not depend on where the virtual ego sits). Results come back in task order and are put back in
held-out order, so the outcome does not depend on the engine or the number of workers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import TrialEvidence
from pasmap.experiments.dut.config import DutExperimentConfig
from pasmap.experiments.dut.folds import FoldCache, FoldJob, FoldResult, evaluate_fold, method_names
from pasmap.experiments.dut.prepare import PreparedInteraction
from pasmap.experiments.dut.scoring import InteractionScores
from pasmap.experiments.engine import run_tasks

__all__ = ["FoldInputs", "SplitResult", "evaluate_split", "fold_group", "run_folds", "split_jobs"]


@dataclass(frozen=True)
class FoldInputs:
    """What every fold task reads: the config and each placement's prepared interactions."""

    config: DutExperimentConfig
    data: dict[str, list[PreparedInteraction]]


@dataclass(frozen=True)
class SplitResult:
    """The folds of one placement and split, put together.

    Attributes
    ----------
    scores : dict of method -> list of InteractionScores
        Held-out scores, in the order of the placement's interactions.
    folds : list of dict
        Per fold, in held-out order: the held-out group and what was chosen on training groups.
    evidence : list of TrialEvidence
        Driver-evidence records in interaction order (empty without ``evidence``).
    warning : dict of method -> dict of group -> float
        Each held-out group's warning threshold per method (empty without ``evidence``).
    maps : dict of (interaction, step) -> dict of method -> ndarray
        The example maps asked for.
    """

    scores: dict[str, list[InteractionScores]]
    folds: list[dict[str, Any]]
    evidence: list[TrialEvidence]
    warning: dict[str, dict[str, float]]
    maps: dict[tuple[int, int], dict[str, NDArray[np.float64]]]


def split_jobs(data: Sequence[PreparedInteraction], placement: str, split: str, **options: Any) -> list[FoldJob]:
    """One :class:`FoldJob` per group of ``split`` (sorted), with ``options`` (see :class:`FoldJob`).

    Raises
    ------
    PasmapError
        With fewer than two groups (a fold would have nothing to train on).
    """
    groups = sorted({d.group(split) for d in data})
    if len(groups) < 2:
        raise PasmapError(
            f"split by {split}: only one group ({', '.join(groups)}); need at least two to train and test"
        )
    return [FoldJob(placement, split, group, **options) for group in groups]


def fold_group(jobs: Sequence[FoldJob], shared: FoldInputs) -> list[FoldResult]:
    """Task of the engine: the folds ``jobs`` one after the other, sharing their fitted encoders."""
    cache = FoldCache()
    return [evaluate_fold(shared.data[job.placement], job, shared.config, cache) for job in jobs]


def _tasks(jobs: Sequence[FoldJob], data: dict[str, list[PreparedInteraction]]) -> list[list[FoldJob]]:
    """Jobs grouped by their held-out interactions (episode ids), in order of first appearance."""
    tasks: dict[frozenset[str], list[FoldJob]] = {}
    for job in jobs:
        held_out = frozenset(d.episode.episode_id for d in data[job.placement] if d.group(job.split) == job.held_out)
        tasks.setdefault(held_out, []).append(job)
    return list(tasks.values())


def _collect(results: Sequence[FoldResult], n: int, names: list[str]) -> SplitResult:
    """The folds of one placement and split back in interaction and held-out order."""
    scores: dict[str, list[Any]] = {name: [None] * n for name in names}
    evidence: list[Any] = [None] * n
    warning: dict[str, dict[str, float]] = {}
    maps: dict[tuple[int, int], dict[str, NDArray[np.float64]]] = {}
    folds = []
    for result in sorted(results, key=lambda r: r.job.held_out):
        folds.append(result.record)
        for name in names:
            for i, interaction in zip(result.test, result.scores[name], strict=True):
                scores[name][i] = interaction
        for i, record in zip(result.test, result.evidence, strict=False):
            evidence[i] = record
        for name, threshold in result.warning.items():
            warning.setdefault(name, {})[result.job.held_out] = threshold
        maps.update(result.maps)
    return SplitResult(scores, folds, [e for e in evidence if e is not None], warning, maps)


def run_folds(
    jobs: Sequence[FoldJob],
    inputs: FoldInputs,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
) -> dict[tuple[str, str], SplitResult]:
    """Every fold of ``jobs`` on the task engine, by ``(placement, split)``.

    Parameters
    ----------
    jobs : sequence of FoldJob
        The folds (:func:`split_jobs`); the jobs of one placement and split must agree on their options.
    inputs : FoldInputs
        Sent once to every worker.
    scheduler, workers, progress
        As :func:`pasmap.experiments.engine.run_tasks`; the results do not depend on them.
    """
    tasks = _tasks(jobs, inputs.data)
    done = run_tasks(
        fold_group,
        tasks,
        inputs,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        desc="outer folds",
        unit="fold",
        sizes=[len(task) for task in tasks],
    )
    by_split: dict[tuple[str, str], list[FoldResult]] = {}
    for result in (r for task in done for r in task):
        by_split.setdefault((result.job.placement, result.job.split), []).append(result)
    out = {}
    for (placement, split), results in by_split.items():
        job = results[0].job
        names = method_names(inputs.config, job.feature_ablations, job.best_model)
        out[(placement, split)] = _collect(results, len(inputs.data[placement]), names)
    return out


def evaluate_split(
    data: list[PreparedInteraction],
    split: str,
    config: DutExperimentConfig,
    *,
    scheduler: str | None = "synchronous",
    workers: int = 1,
    progress: bool = False,
    **options: Any,
) -> SplitResult:
    """Leave one group (clip or session) out on one placement's interactions: fit on the others, score it.

    ``options`` are those of :class:`~pasmap.experiments.dut.folds.FoldJob` (``feature_ablations``,
    ``best_model``, ``evidence``, ``examples``); by default the folds run one by one in this process.
    """
    jobs = split_jobs(data, "", split, **options)
    return run_folds(jobs, FoldInputs(config, {"": data}), scheduler=scheduler, workers=workers, progress=progress)[
        ("", split)
    ]
