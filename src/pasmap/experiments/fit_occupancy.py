"""``pasmap fit occupancy``: fit a people-as-sensors model on simulated trials and save it.

Trials are split by trial within each subject (as ``reproduce occupancy`` does); the model is
fitted on the training trials; the online mapper's warning threshold (and the standard grid's)
is fixed on the validation trials (the lowest threshold whose 95% Clopper-Pearson upper bound of the
share of those without a hidden pedestrian that warn is within 10%) and
saved with the model, with the study, the split and the mapping configuration, so that
``pasmap replay`` can report lead times on trials the model never saw.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from tqdm import tqdm

from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import calibrate_thresholds
from pasmap.experiments.io import report_written
from pasmap.experiments.online_trials import evaluate_trial, fit_model, study_config
from pasmap.experiments.simstudy import check_simulated_k, check_simulated_split
from pasmap.imputation import PeopleAsSensors
from pasmap.online import MapperConfig
from pasmap.pipeline import MappingConfig, map_episode
from pasmap.sim import simulate_study
from pasmap.splits import split_by_trial
from pasmap.variants import VARIANTS

__all__ = ["fit_and_save", "run_from_args"]

#: Shares of the simulated trials that fit the model and fix the warning thresholds.
TRAIN_FRACTION, VALIDATION_FRACTION = 0.2, 0.1
#: Short names accepted by ``--model`` (and every full variant name).
MODEL_KINDS = {"paper": "people_as_sensors", "calibrated": "people_as_sensors_calibrated", **{k: k for k in VARIANTS}}


def fit_and_save(
    n_trials: int,
    seed_value: int,
    kind: str,
    n_actions: int,
    out: Path,
    progress: bool = True,
    train_fraction: float = TRAIN_FRACTION,
    validation_fraction: float = VALIDATION_FRACTION,
) -> tuple[PeopleAsSensors, dict[str, Any]]:
    """Simulate, fit, fix the warning thresholds on validation trials and save to ``out``."""
    if kind not in MODEL_KINDS:
        raise PasmapError(f"unknown --model {kind!r}; one of {sorted(MODEL_KINDS)}")
    variant = MODEL_KINDS[kind]
    study, _ = study_config(n_trials)
    episodes = simulate_study(study, seed=seed_value, progress=progress)
    split = split_by_trial([e.group for e in episodes], train_fraction, validation_fraction, seed_value)
    mapping = MappingConfig()
    training = [
        map_episode(episodes[i], mapping)
        for i in tqdm(split["train"], desc="mapping training trials", disable=not progress, file=sys.stderr)
    ]
    model = fit_model(training, variant, n_actions, seed_value)
    methods = {"online": MapperConfig(lidar=mapping.lidar, driver_grid=mapping.grid, window=mapping.window)}
    records = [
        evaluate_trial(episodes[i], model, mapping, methods)[0]
        for i in tqdm(split["validation"], desc="validation trials", disable=not progress, file=sys.stderr)
    ]
    thresholds = calibrate_thresholds(records, ["online", "standard_grid"])
    extra = {
        "fitted_on": "pasmap simulator",
        "variant": variant,
        "study": {"n_trials": n_trials, "seed": seed_value},
        "split": split,
        "mapping": {"grid": asdict(mapping.grid), "window": asdict(mapping.window)},
        "warning_threshold": thresholds,
        "warning_threshold_mapper": "MapperConfig() (filtered, log-odds sum, all drivers)",
    }
    model.save(out, extra=extra)
    return model, extra


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap fit occupancy``: checks everything it can, then fits."""
    # Test trials too: they are what ``pasmap replay`` shows by default.
    sizes = check_simulated_split(args.trials, TRAIN_FRACTION, VALIDATION_FRACTION, args.seed)
    check_simulated_k(args.k, sizes["train"], args.trials)
    _, extra = fit_and_save(args.trials, args.seed, args.model, args.k, args.out, progress=not args.no_progress)
    print(f"warning thresholds {extra['warning_threshold']}")
    report_written(args.out)
    return 0
