"""Command-line interface: ``pasmap reproduce ...`` and ``pasmap data ...``.

Each experiment module owns its own arguments (``add_arguments``) and entry point
(``run_from_args``); this module only dispatches and turns user errors into one-line messages.
Experiment modules are imported lazily so that ``pasmap --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from pasmap.errors import PasmapError

__all__ = ["build_parser", "main"]


def _occupancy() -> object:
    from pasmap.experiments import occupancy

    return occupancy


def _landmarks() -> object:
    from pasmap.experiments import landmarks

    return landmarks


def _dut() -> object:
    from pasmap.experiments import dut

    return dut


def _sensor_models() -> object:
    from pasmap.experiments import sensor_models

    return sensor_models


def _online() -> object:
    from pasmap.experiments import online

    return online


def _fit_occupancy() -> object:
    from pasmap.experiments import fit_occupancy

    return fit_occupancy


def _replay() -> object:
    from pasmap.experiments import replay

    return replay


def _fetch() -> object:
    from pasmap.datasets import fetch

    return fetch


_REPRODUCE: dict[str, tuple[Callable[[], object], str]] = {
    "occupancy": (_occupancy, "Case 1 (Table I, Figs. 4-6) on the built-in crosswalk simulator"),
    "landmarks": (_landmarks, "Case 2 (Table II, Fig. 8) on the JAAD dataset"),
    "dut": (_dut, "Case 1 on real drivers: the DUT crosswalk trajectories"),
    "online": (_online, "the online mapper: one shot vs memory, one vs several drivers, log-odds vs Dempster-Shafer"),
    "sensor-models": (_sensor_models, "driver sensor models compared: history, k-means/GMM actionlets, learned"),
}


def build_parser() -> argparse.ArgumentParser:
    """Build the full argument parser (experiment modules add their own options)."""
    parser = argparse.ArgumentParser(
        prog="pasmap",
        description="People as sensors: impute occluded map regions from other drivers' actions.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    reproduce = commands.add_parser("reproduce", help="reproduce a table/figure of the paper")
    experiments = reproduce.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    for name, (loader, help_text) in _REPRODUCE.items():
        sub = experiments.add_parser(name, help=help_text, description=help_text)
        _attach(sub, loader)

    data = commands.add_parser("data", help="dataset utilities")
    data_commands = data.add_subparsers(dest="data_command", required=True, metavar="ACTION")
    fetch = data_commands.add_parser("fetch", help="download a public dataset's annotations")
    _attach(fetch, _fetch)

    fit = commands.add_parser("fit", help="fit and save a model")
    fit_commands = fit.add_subparsers(dest="fit_command", required=True, metavar="MODEL")
    _attach(fit_commands.add_parser("occupancy", help="people-as-sensors occupancy model on the simulator"), _fit_occupancy)
    _attach(commands.add_parser("replay", help="run the online mapper over a trial or DUT clip; MCAP, GIF, JSON"), _replay)
    return parser


def _attach(parser: argparse.ArgumentParser, loader: Callable[[], object]) -> None:
    """Let an experiment module add its options and entry point to ``parser``.

    A module that cannot be imported (an optional part missing from this install) leaves a
    command that explains why instead of breaking the whole CLI.
    """
    try:
        module = loader()
    except ImportError as error:
        reason = str(error)

        def unavailable(_: argparse.Namespace) -> int:
            raise PasmapError(f"this command is not available in this installation: {reason}")

        parser.set_defaults(_run=unavailable)
        return
    module.add_arguments(parser)  # type: ignore[attr-defined]
    parser.set_defaults(_run=module.run_from_args)  # type: ignore[attr-defined]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except PasmapError as error:
        print(f"pasmap: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pasmap: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
