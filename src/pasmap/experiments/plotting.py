"""``pasmap plot STUDY``: redraw a study's figures from the files its run saved.

Each study's ``plots`` module draws from saved results only (its JSON and, where a figure needs
maps, an npz written beside them), through one function, ``redraw(results_dir, out_dir)``. This
module only finds that function; it imports no study until the command runs.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from pasmap.errors import PasmapError
from pasmap.experiments.choices import PLOT_STUDIES
from pasmap.experiments.io import ensure_out_dir, report_written

__all__ = ["redraw", "run_from_args"]


def redraw(study: str, results_dir: Path, out_dir: Path | None = None) -> list[Path]:
    """Redraw every figure of ``study`` from ``results_dir`` into ``out_dir`` (default: the same folder).

    Raises
    ------
    PasmapError
        For an unknown study, or a results folder that lacks a file the figures are drawn from.
    """
    if study not in PLOT_STUDIES:
        raise PasmapError(f"unknown study {study!r}; one of {', '.join(PLOT_STUDIES)}")
    module = importlib.import_module(f"pasmap.experiments.{PLOT_STUDIES[study]}.plots")
    out = ensure_out_dir(out_dir if out_dir is not None else results_dir)
    return list(module.redraw(Path(results_dir), out))


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap plot STUDY``."""
    out = args.out if args.out is not None else args.source
    redraw(args.study, args.source, out)
    report_written(out)
    return 0
