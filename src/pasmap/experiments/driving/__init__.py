"""``pasmap reproduce driving``: a closed-loop ego plans its speed on the maps; safety and time per policy.

``config`` (parameters), ``policies`` (mapper + planner wired to the simulator), ``metrics``
(per-trial measures), ``fitting`` (the open loop: sensor models, ``best`` chosen on validation),
``runner`` (the study), ``report`` (``driving.json`` from the closed-loop rows, ``driving.md``),
``plots`` (the figure, from ``driving.json`` only), ``replay`` (``pasmap replay --closed-loop``).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from pasmap.experiments.driving.config import DrivingConfig, quick_config

__all__ = ["DrivingConfig", "quick_config", "run", "run_from_args"]


def __getattr__(name: str) -> Any:
    """``run`` (:func:`pasmap.experiments.driving.runner.run`), imported when first asked for."""
    if name == "run":
        from pasmap.experiments.driving.runner import run

        return run
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
