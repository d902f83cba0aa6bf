"""Driver sensor models compared on the simulator (``pasmap reproduce sensor-models``).

Which model of the observed driver extracts the most from its behaviour? Every candidate is the
same :class:`~pasmap.imputation.PeopleAsSensors` estimator with the calibrated options (driver
evidence fused into hidden cells, base-rate prior) and another sensor model:

- ``distance_only`` -- the reference: k-means actionlets of the distance to the crosswalk alone
  (where the car is, not how it moves);
- ``kmeans`` -- the paper's hard actionlets over distance, speeds and accelerations;
- ``gmm`` -- soft actionlets (Gaussian-mixture responsibilities);
- ``mlp`` -- a learned per-cell classifier turned into a likelihood ratio;
- ``approach`` / ``approach_mlp`` -- k-means actionlets / the learned classifier over the window
  features followed by the summaries of the approach so far (:mod:`pasmap.approach`: speed drop
  since the peak, 1 s and 2 s mean accelerations, time since the peak);
- ``kmeans_paper`` -- the paper's recipe as Table I runs it (k = 10, 0.5 s, every cell fused,
  hidden cells at 0.5), reported unchanged, never selected.

Histories of 0.5 s (the paper), 1 s (MAVOI), 2 s and 3 s are recomputed from the tracker's per-step
estimate (``EpisodeFrames.distance_m``/``speed_mps``/``accel_mps2``); every model is scored on the
same steps (those with a full 0.5 s window; a longer window is padded with the first estimate, as
a tracker that has just acquired the car would). The grid model x history x k x seed is fitted on
the training trials and scored on the validation trials as engine tasks
(:func:`pasmap.experiments.engine.run_tasks`); each family keeps its configuration with the best
validation frame AP, warning thresholds are fixed on out-of-fold scores of the training and
validation trials (folds by trial within subject, every model refitted per fold:
:mod:`~pasmap.experiments.sensor_models.thresholds`), and only then are the test trials mapped and
scored, once, with the driver-evidence measures of
:mod:`pasmap.evaluation.driver_evidence`.

``config`` (parameters, the grid), ``trials`` (what a task keeps of a trial, features, the mapping
and test-scoring tasks), ``fitting`` (fit, validate, choose per family), ``thresholds`` (the
out-of-fold warning thresholds), ``runner`` (the study),
``report`` (table and Markdown), ``plots`` (figures from ``sensor_models.json``).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from pasmap.experiments.engine import check_scheduler
from pasmap.experiments.io import report_written
from pasmap.experiments.sensor_models.config import REFERENCE, TARGETS, SensorModelsConfig, quick_config
from pasmap.experiments.sensor_models.report import sensor_models_markdown
from pasmap.experiments.sensor_models.runner import run
from pasmap.experiments.simstudy import check_simulated_split

__all__ = [
    "REFERENCE",
    "TARGETS",
    "SensorModelsConfig",
    "quick_config",
    "run",
    "run_from_args",
    "sensor_models_markdown",
]


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce sensor-models``."""
    config = quick_config(args.seed) if args.quick else SensorModelsConfig(seed=args.seed)
    overrides: dict[str, Any] = {"scheduler": args.scheduler, "workers": args.workers, "target": args.target}
    if args.trials is not None:
        overrides["n_trials"] = args.trials
    if args.families is not None:
        overrides["families"] = tuple(args.families)
    config = replace(config, **overrides)  # its __post_init__ checks the values
    check_simulated_split(config.n_trials, config.train_fraction, config.validation_fraction, config.seed)
    check_scheduler(config.scheduler)
    table = run(config, args.out, progress=not args.no_progress)
    print(sensor_models_markdown(table))
    report_written(args.out)
    return 0
