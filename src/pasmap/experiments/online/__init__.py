"""The online mapper on the simulator (``pasmap reproduce online``).

Compares, on the same test trials, the one-shot single-driver mapper (the batch method frame by
frame, the reference) with memory over time ("filtered"), with every tracked car as a sensor
("all drivers") and with the Dempster-Shafer rule instead of the log-odds sum, by the
driver-evidence scores (:mod:`pasmap.evaluation.driver_evidence`): the world map of
each method is read at the observed driver's grid cells (true pose), where the batch pipeline
scores, so the pedestrian cells, truth and lidar sightings are exactly the batch ones.
Warning thresholds are fixed on validation trials; intervals are paired bootstraps over test trials.

``config`` (parameters, the methods), ``runner`` (the study), ``report`` (Markdown from the table).
"""

from __future__ import annotations

import argparse

from pasmap.experiments.io import report_written
from pasmap.experiments.online.config import MAX_CARS, METHODS, REFERENCE, OnlineExperimentConfig
from pasmap.experiments.online.report import online_markdown, summary_lines
from pasmap.experiments.online.runner import run
from pasmap.experiments.simstudy import check_simulated_k, check_simulated_split

__all__ = ["MAX_CARS", "METHODS", "REFERENCE", "OnlineExperimentConfig", "online_markdown", "run", "run_from_args"]


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce online``."""
    config = OnlineExperimentConfig(
        n_trials=args.trials,
        seed=args.seed,
        n_actions=args.k,
        lead_cars=args.lead_cars,
        left_lane_cars=args.left_lane_cars,
    )
    sizes = check_simulated_split(config.n_trials, config.train_fraction, config.validation_fraction, config.seed)
    check_simulated_k(config.n_actions, sizes["train"], config.n_trials)
    table = run(config, args.out, progress=not args.no_progress)
    for line in summary_lines(table):
        print(line)
    report_written(args.out)
    return 0
