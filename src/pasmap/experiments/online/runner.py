"""``pasmap reproduce online``: simulate, split, fit, run every mapper variant on the trials, score, write.

Each trial is mapped by the batch pipeline (truth, driver cells) and run frame by frame through
each online mapper variant (:func:`pasmap.experiments.online_trials.evaluate_trial`); warning
thresholds are fixed on validation trials, intervals are paired bootstraps over test trials.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import TrialEvidence, calibrate_thresholds
from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.experiments.io import ensure_out_dir, write_json
from pasmap.experiments.online.config import METHODS, REFERENCE, OnlineExperimentConfig
from pasmap.experiments.online.report import online_markdown
from pasmap.experiments.online_trials import evaluate_trial, fit_model, study_config
from pasmap.online import MapperConfig
from pasmap.pipeline import MappingConfig, map_episode
from pasmap.sim import simulate_study
from pasmap.splits import split_by_trial

__all__ = ["mapper_configs", "run"]


def mapper_configs(mapping: MappingConfig) -> dict[str, MapperConfig]:
    """The mapper of every method of :data:`~pasmap.experiments.online.config.METHODS` on ``mapping``'s sensors.

    Parameters
    ----------
    mapping : MappingConfig
        The batch pipeline's configuration (lidar, inverse sensor model, driver grid, window).

    Returns
    -------
    dict of str to MapperConfig
        By method name, in the order of ``METHODS``.
    """
    base = MapperConfig(
        lidar=mapping.lidar,
        inverse_sensor_model=mapping.inverse_sensor_model,
        driver_grid=mapping.grid,
        window=mapping.window,
    )
    return {name: replace(base, **options) for name, options in METHODS.items()}


def run(config: OnlineExperimentConfig, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run the comparison and write ``online.json``, ``online.md`` and ``config.json`` to ``out_dir``.

    Parameters
    ----------
    config : OnlineExperimentConfig
        Every parameter of the study.
    out_dir : Path
        Results folder (created when missing).
    progress : bool
        Show progress bars on stderr.

    Returns
    -------
    dict
        The result table (the content of ``online.json``).

    Raises
    ------
    PasmapError
        When the split leaves no validation or no test trials.
    """
    out = ensure_out_dir(out_dir)
    study, several = study_config(config.n_trials, config.lead_cars, config.left_lane_cars)
    episodes = simulate_study(study, seed=config.seed, progress=progress)
    split = split_by_trial([e.group for e in episodes], config.train_fraction, config.validation_fraction, config.seed)
    if not split["test"] or not split["validation"]:
        raise PasmapError(f"{config.n_trials} trials leave no validation or test trials; use more --trials")
    training = [
        map_episode(episodes[i], config.mapping)
        for i in tqdm(split["train"], desc="mapping training trials", disable=not progress, file=sys.stderr)
    ]
    model = fit_model(training, config.variant, config.n_actions, config.seed)
    methods = mapper_configs(config.mapping)
    names = [*methods, "standard_grid"]
    records: dict[str, list[TrialEvidence]] = {"validation": [], "test": []}
    rates: dict[str, list[float]] = {name: [] for name in methods}
    most_drivers = 0
    for part in ("validation", "test"):
        for i in tqdm(split[part], desc=f"online {part} trials", disable=not progress, file=sys.stderr):
            record, rate, n_drivers = evaluate_trial(episodes[i], model, config.mapping, methods)
            records[part].append(record)
            most_drivers = max(most_drivers, n_drivers)
            for name, value in rate.items():
                rates[name].append(value)
    thresholds = calibrate_thresholds(records["validation"], names)
    block = driver_evidence_block(records["test"], names, REFERENCE, thresholds, n_boot=config.n_boot, seed=config.seed)
    table = {
        "driver_evidence": block,
        "several_drivers_in_scenes": several,
        "most_drivers_in_a_frame": most_drivers,
        "update_rate_fps_median": {name: float(np.median(v)) for name, v in rates.items()},
        "n_trials": {part: len(idx) for part, idx in split.items()},
        "methods": METHODS,
    }
    write_json(out / "online.json", table)
    write_json(out / "config.json", asdict(config))
    (out / "online.md").write_text(online_markdown(table), encoding="utf-8")
    return table
