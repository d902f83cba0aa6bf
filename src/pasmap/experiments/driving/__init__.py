"""``pasmap reproduce driving``: a closed-loop ego plans its speed on the maps; safety and time per policy.

``config`` (parameters), ``policies`` (mapper + planner wired to the simulator), ``metrics``
(per-trial measures, intervals), ``runner`` (the study), ``report`` and ``plots`` (from saved
results), ``replay`` (``pasmap replay --closed-loop``).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from pasmap.experiments.driving.config import DrivingConfig, quick_config

__all__ = ["run_from_args"]


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce driving``."""
    from pasmap.experiments.engine import check_scheduler
    from pasmap.experiments.simstudy import check_simulated_split

    config = quick_config(args.seed) if args.quick else DrivingConfig(seed=args.seed)
    overrides: dict[str, Any] = {"scheduler": args.scheduler, "workers": args.workers}
    if args.trials is not None:
        overrides["n_trials"] = args.trials
    config = replace(config, **overrides)
    check_simulated_split(config.n_trials, config.train_fraction, config.validation_fraction, config.seed)
    check_scheduler(config.scheduler)
    from pasmap.experiments.driving import report, runner
    from pasmap.experiments.io import report_written

    table = runner.run(config, args.out, progress=not args.no_progress)
    print(report.results_table(table))
    print(report.paired_table(table))
    report_written(args.out)
    return 0
