"""Case 1 on the built-in simulator: Table I and Figs. 4-6 (``pasmap reproduce occupancy``).

Simulate the study, split trials (by trial, every subject in every split), map every trial
(ground truth, the ego's standard grid, driver features), choose k on validation trials, fit the
people-as-sensors model on the training trials and score both maps on the test trials.

One module per job: :mod:`~.config` (parameters), :mod:`~.training` (the stacked training and
validation maps), :mod:`~.fitting` (k, pooling, clamps; per held-out subject too),
:mod:`~.thresholds` (out-of-fold warning thresholds), :mod:`~.tasks` (the engine's mapping and
scoring tasks), :mod:`~.report` (``table1.json``, ``table1.md``), :mod:`~.figure_data` (what the
figures show, saved) and :mod:`~.plots` (the figures, from saved results only); :mod:`~.runner`
wires them in order.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from pasmap.errors import PasmapError
from pasmap.experiments.engine import check_scheduler
from pasmap.experiments.io import report_written, write_json
from pasmap.experiments.occupancy.config import OccupancyExperimentConfig, config_dict, quick_config
from pasmap.experiments.occupancy.report import table1_markdown
from pasmap.experiments.occupancy.runner import run
from pasmap.experiments.simstudy import check_simulated_k, check_simulated_split
from pasmap.imputation import TooFewMapsError

__all__ = ["OccupancyExperimentConfig", "quick_config", "run", "run_from_args", "table1_markdown"]


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce occupancy``: checks everything it can, then runs."""
    config = quick_config(args.seed) if args.quick else OccupancyExperimentConfig(seed=args.seed)
    check_scheduler(args.scheduler)
    overrides: dict[str, Any] = {"workers": args.workers, "scheduler": args.scheduler}
    if args.trials is not None:
        overrides["n_trials"] = args.trials
    if args.k is not None:
        overrides["n_actions"] = args.k
    config = replace(config, **overrides)  # its __post_init__ checks the values
    sizes = check_simulated_split(config.n_trials, config.train_fraction, config.validation_fraction, config.seed)
    check_simulated_k(config.n_actions, sizes["train"], config.n_trials)
    try:
        table = run(config, args.out, progress=not args.no_progress)
    except TooFewMapsError as error:  # found only once the training trials are mapped
        raise PasmapError(f"--k {config.n_actions}: {error}") from None
    if "k" in table:  # config.json with the k every model was fitted with
        write_json(Path(args.out) / "config.json", {"experiment": "occupancy", **config_dict(config, table["k"])})
    print(table1_markdown(table))
    report_written(args.out)
    return 0
