"""The protocol of ``pasmap reproduce occupancy``, one step a line: simulate, split, map the training and
validation trials, choose and fit, leave one subject out, fix the warning thresholds, map and score
the test trials, write the tables and the figures."""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from pasmap.allocator import release_freed_memory
from pasmap.experiments.engine import run_tasks
from pasmap.experiments.io import ensure_out_dir, write_json
from pasmap.experiments.occupancy import figure_data, report
from pasmap.experiments.occupancy.config import LOSO_VARIANTS, OccupancyExperimentConfig, config_dict, study_of
from pasmap.experiments.occupancy.fitting import fit_all
from pasmap.experiments.occupancy.tasks import ExampleSteps, ScoringShared, map_trials, score_test_trials
from pasmap.experiments.occupancy.thresholds import loso_warning_thresholds, out_of_fold_scores, warning_thresholds
from pasmap.experiments.occupancy.training import stack_pool
from pasmap.experiments.scoring import TrialResult
from pasmap.experiments.simulation import simulate_study_on_engine
from pasmap.experiments.trial_store import TrialStore
from pasmap.imputation import PeopleAsSensors
from pasmap.sim import StudyConfig, simulate_trials
from pasmap.splits import split_by_trial
from pasmap.trajectory import Episode
from pasmap.variants import VARIANTS

__all__ = ["run", "save_figure_data"]


class _Laps:
    """Wall time of each step, in seconds (``timings.json``; kept apart, it differs run to run).

    A step ends by giving the heap's free memory back (:func:`release_freed_memory`): the next
    step does not reuse the blocks of this one, and so the process does not keep them resident.
    """

    def __init__(self) -> None:
        self.started = self.since = time.perf_counter()
        self.timings: dict[str, float] = {}

    def __call__(self, name: str) -> None:
        release_freed_memory()
        now = time.perf_counter()
        self.timings[name] = round(now - self.since, 3)
        self.since = now

    def total(self) -> dict[str, float]:
        return {**self.timings, "total_s": round(time.perf_counter() - self.started, 3)}


def save_figure_data(
    out: Path,
    config: OccupancyExperimentConfig,
    models: dict[str, PeopleAsSensors],
    test: Sequence[figure_data.Candidate],
    split: dict[str, list[int]],
    results: Sequence[TrialResult],
    methods: list[str],
    warning: dict[str, float],
    simulated: dict[str, Any],
    example_steps: ExampleSteps | None = None,
) -> None:
    """Save what the figures show into ``out`` (``figure_data.json`` and ``.npz``); ``test`` are
    the test trials' example candidates (a picked one is simulated again), ``simulated``
    :func:`figure_data.simulation_data` of every trial."""
    load = partial(_test_trial, study_of(config), config.seed, split["test"])
    data = figure_data.collect(config, models, test, split, results, methods, warning, simulated, load, example_steps)
    figure_data.save(out, data)


def _test_trial(study: StudyConfig, seed: int, test: list[int], position: int) -> Episode:
    """Test trial ``position`` (of ``test``, indices into ``study``), simulated again."""
    return simulate_trials(study, seed, [test[position]])[0]


def _draw_task(name: str, out: Path) -> str:
    """An engine task: draw the study's figure ``name`` from the figure data saved in ``out``."""
    from pasmap.experiments.occupancy import plots

    return str(plots.redraw(out, out, (name,))[0])


def _draw_beside(out: Path, engine: dict[str, Any]) -> Future[list[str]] | None:
    """Start drawing the figures from the saved figure data in local worker processes, from a
    thread of this process, so that this process can go on meanwhile; None where the engine has
    no local workers (the caller then draws them itself)."""
    if engine["scheduler"] is not None or engine["workers"] < 2:
        return None
    background = ThreadPoolExecutor(max_workers=1)
    quiet = {**engine, "progress": False}
    drawing = background.submit(lambda: run_tasks(_draw_task, list(figure_data.FIGURES), out, **quiet))
    background.shutdown(wait=False)
    return drawing


def run(config: OccupancyExperimentConfig, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run the whole experiment and write every result file into ``out_dir``; returns table1."""
    out = ensure_out_dir(out_dir)
    lap = _Laps()
    engine: dict[str, Any] = {"scheduler": config.scheduler, "workers": config.workers, "progress": progress}
    methods = ["standard_grid", *VARIANTS]
    loso_methods = ["standard_grid", *LOSO_VARIANTS]

    study = study_of(config)
    episodes = simulate_study_on_engine(study, config.seed, engine)
    lap("simulate_s")
    split = split_by_trial([e.group for e in episodes], config.train_fraction, config.validation_fraction, config.seed)
    simulated = figure_data.simulation_data(episodes)
    test = [figure_data.Candidate.of(episodes[i]) for i in split["test"]]
    fitted_on = [episodes[i] for i in split["train"] + split["validation"]]
    del episodes  # the test trials are simulated again where they are scored; the others are let go once mapped
    # The training and validation maps are kept once, stacked in files (the pool); per-trial frames are let go.
    pool = stack_pool(map_trials(fitted_on, config.mapping, engine), maps_in_files=True)
    del fitted_on
    is_train = np.arange(len(pool.groups)) < len(split["train"])
    training, validation = pool.subset(is_train), pool.subset(~is_train)
    lap("map_train_validation_s")

    chosen, loso_models, loso_tuning = fit_all(config, training, validation, progress)
    lap("fit_and_tune_s")
    oof, loso_oof = out_of_fold_scores(config, pool, chosen.models, loso_models, progress)
    warning, choices = warning_thresholds(config, oof, methods)
    loso_warning, loso_choices = loso_warning_thresholds(config, loso_oof, loso_methods)
    n_training_maps = training.features.shape[0]
    del training, validation, pool, oof, loso_oof
    lap("warning_thresholds_s")

    shared = ScoringShared(config.mapping, chosen.models, config.threshold, chosen.psi_thresholds, loso_models)
    with TrialStore() as results:  # the test trials' records, in files: memory stays flat in their number
        sums, example_steps = score_test_trials(study, config.seed, split["test"], shared, engine, results)
        lap("map_and_score_test_s")

        table = report.table1(
            config, chosen.k, chosen.k_search, split, results, sums, n_training_maps,
            chosen.tuning, chosen.clamps, loso_tuning,
        )  # fmt: skip
        save_figure_data(out, config, chosen.models, test, split, results, methods, warning, simulated, example_steps)
        lap("figure_data_s")
        drawing = _draw_beside(out, engine)  # the figures are drawn while the evidence is scored
        report.add_driver_evidence(
            table, config, results, methods, warning, choices, loso_methods, loso_warning, loso_choices
        )
        lap("driver_evidence_s")
    if drawing is None:
        from pasmap.experiments.occupancy import plots

        plots.redraw(out, out)
    else:
        drawing.result()
    lap("figures_s")

    timings = lap.total()
    write_json(out / "table1.json", table)
    (out / "table1.md").write_text(report.table1_markdown(table), encoding="utf-8")
    write_json(out / "config.json", {"experiment": "occupancy", **config_dict(config)})
    write_json(out / "timings.json", timings)
    return table
