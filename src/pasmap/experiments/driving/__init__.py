"""``pasmap reproduce driving``: a closed-loop ego plans its speed on the maps; safety and time per policy.

``config`` (parameters), ``policies`` (mapper + planner wired to the simulator), ``metrics``
(per-trial measures, intervals), ``runner`` (the study), ``report`` and ``plots`` (from saved
results), ``replay`` (``pasmap replay --closed-loop``).
"""

from __future__ import annotations

import argparse
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from pasmap.experiments.argtypes import MAX_TRIALS, int_in_range, seed, trial_count
from pasmap.experiments.driving.config import DrivingConfig, quick_config

__all__ = ["add_arguments", "run_from_args"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pasmap reproduce driving``."""
    parser.add_argument("--trials", type=trial_count, default=None,
                        help=f"simulated trials (default {DrivingConfig.n_trials}; 40 with --quick; at most {MAX_TRIALS:,})")
    parser.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    parser.add_argument("--out", type=Path, default=Path("results/driving"), help="output folder (default results/driving)")
    parser.add_argument("--scheduler", default=None,
                        help="address of a running Dask scheduler, tcp://host:port (default: a local cluster; "
                             "'synchronous' runs without Dask)")
    cpus = os.cpu_count() or 1
    parser.add_argument("--workers", type=int_in_range(1, cpus), default=min(2, cpus),
                        help=f"local Dask worker processes (default 2, at most {cpus}, the CPUs)")
    parser.add_argument("--quick", action="store_true", help="a small run for smoke tests (40 trials, two taus)")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce driving``."""
    from pasmap.experiments.occupancy import check_split
    from pasmap.experiments.sweep import check_scheduler

    config = quick_config(args.seed) if args.quick else DrivingConfig(seed=args.seed)
    overrides: dict[str, Any] = {"scheduler": args.scheduler, "workers": args.workers}
    if args.trials is not None:
        overrides["n_trials"] = args.trials
    config = replace(config, **overrides)
    check_split(config.n_trials, config.train_fraction, config.validation_fraction, config.seed)
    check_scheduler(config.scheduler)
    from pasmap.experiments.driving import report, runner

    table = runner.run(config, args.out, progress=not args.no_progress)
    print(report.results_table(table))
    print(report.paired_table(table))
    print(f"pasmap: results written to {args.out}/")
    return 0
