"""Case 1 on real drivers: occupancy grids on the DUT crosswalk (``pasmap reproduce dut``).

Load the crosswalk clips, infer the crossing band from pedestrian crossings, build one episode per
observed driver with a virtual ego behind it, map every episode with the shared Case 1 pipeline
(:func:`pasmap.pipeline.map_episode`) and score three methods with clip- (and session-) grouped
splits: the standard grid, the paper's people-as-sensors recipe, and the calibrated variant whose
data-dependent options (hidden-cell base rate, strength sharing, decision threshold) are learned
on the training clips only. Two ablations: the paper's recipe fused into hidden cells only, and the
calibrated prior without the driver (k = 1 actionlet), which separates what the driver adds from
what the base rate adds. On the main placement, each leave-one-clip-out fold also chooses a sensor
model (k-means, GMM or MLP) on its training clips only and scores it beside the paper's. Protocol:
``docs/protocols.md``.

``config`` (parameters), ``prepare`` (mapped interactions), ``folds`` (one outer fold),
``fold_tasks`` (the folds on the task engine), ``scoring`` (per-interaction scores, bootstrap),
``best`` and ``report`` (tables), ``figure_data`` and ``plots`` (figures from saved results),
``runner`` (the study).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pasmap.experiments.dut.config import DutExperimentConfig, Placement, default_placements

__all__ = ["DutExperimentConfig", "Placement", "run", "run_from_args"]


def run(
    config: DutExperimentConfig,
    dut_path: Path,
    out_dir: Path,
    progress: bool = True,
    *,
    workers: int = 2,
    scheduler: str | None = None,
) -> dict[str, Any]:
    """The whole study: :func:`pasmap.experiments.dut.runner.run` (imported when called)."""
    from pasmap.experiments.dut import runner

    return runner.run(config, dut_path, out_dir, progress, workers=workers, scheduler=scheduler)


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce dut``."""
    from pasmap.errors import DataFormatError, PasmapError
    from pasmap.experiments.argtypes import name_list
    from pasmap.experiments.dut.best import best_candidates_from_arg
    from pasmap.experiments.engine import check_scheduler

    clips = tuple(c.strip() for c in args.clips.split(",") if c.strip()) if args.clips else None
    placements = default_placements()
    if args.placements:
        known = {p.name: p for p in placements}
        wanted = name_list(args.placements, "--placements", tuple(known), "ego placement")
        placements = tuple(known[name] for name in wanted)
    if clips is not None and len(set(clips)) != len(clips):
        raise PasmapError(f"--clips: a clip is named twice in {args.clips!r}")
    config = DutExperimentConfig(
        seed=args.seed,
        clips=clips,
        n_bootstrap=args.bootstrap,
        placements=placements,
        best_candidates=best_candidates_from_arg(args.best_candidates),
    )
    check_scheduler(args.scheduler)
    from pasmap.experiments.dut.report import dut_markdown
    from pasmap.experiments.io import report_written

    try:
        table = run(
            config, args.dut, args.out, progress=not args.no_progress, workers=args.workers, scheduler=args.scheduler
        )
    except DataFormatError as error:
        if clips and any(clip in str(error) for clip in clips):  # a clip the data does not have
            raise DataFormatError(f"--clips {args.clips}: {error}") from None
        raise
    print(dut_markdown(table))
    report_written(args.out)
    return 0
