"""The ``pasmap`` parser's building blocks: its help format, the lazy runner and the options several commands share.

Imports nothing numerical: building the parser must stay instant (:mod:`pasmap.cli`).
"""

from __future__ import annotations

import argparse
import importlib
import os

from pasmap.errors import PasmapError
from pasmap.experiments import argtypes

# Names for annotations only: the parser must not pay for importing typing, pathlib or dataclasses.
TYPE_CHECKING = False
if TYPE_CHECKING:
    from collections.abc import Callable
    from typing import NoReturn

    Runner = Callable[[argparse.Namespace], int]
    Subcommands = argparse._SubParsersAction["_Parser"]

__all__: list[str] = []


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` after an option's help, unless there is none or the help gives it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if (
            action.default is None
            or action.default is False
            or action.default == argparse.SUPPRESS
            or "default" in text
            or not (action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE))
        ):
            return text
        return f"{text} (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line in the CLI's style."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"pasmap: error: {message} (see '{self.prog} --help')\n")


def _runner(module_name: str) -> Runner:
    """The ``run_from_args`` of ``module_name``, imported only when the command runs."""

    def run(args: argparse.Namespace) -> int:
        try:
            module = importlib.import_module(module_name)
        except ImportError as error:  # an optional part missing from this installation
            raise PasmapError(f"this command is not available in this installation: {error}") from None
        return int(module.run_from_args(args) or 0)

    return run


def _command(
    subparsers: Subcommands, name: str, summary: str, description: str | None = None
) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name, help=summary, description=description or summary, formatter_class=_HelpFormatter
    )
    return parser


def _runs(parser: argparse.ArgumentParser, run: Runner) -> None:
    """Bind ``run`` and record, for messages and path checks, each option's name and path kind."""
    options = {action.dest: max(action.option_strings, key=len) for action in parser._actions if action.option_strings}
    paths = {
        action.dest: argtypes.PATH_TYPES[action.type]
        for action in parser._actions  # type: ignore[index]
        if action.type in argtypes.PATH_TYPES
    }
    parser.set_defaults(_run=run, _options=options, _paths=paths)


# --- options several commands share -------------------------------------------------------------


def _seed(parser: argparse.ArgumentParser, what: str, default: int | None = 0) -> None:
    parser.add_argument("--seed", type=argtypes.seed, default=default, help=f"random seed of {what}")


def _out(parser: argparse.ArgumentParser, default: str | None, what: str = "folder the results are written to") -> None:
    # A string default goes through ``type`` too, once parsing has succeeded.
    parser.add_argument(
        "--out",
        type=argtypes.output_dir,
        required=default is None,
        default=default,
        help=f"{what} (created if missing)",
    )


def _no_progress(parser: argparse.ArgumentParser, what: str | None) -> None:
    text = f"hide the progress bars ({what})" if what else "accepted by every command; this one shows no progress bar"
    parser.add_argument("--no-progress", action="store_true", help=text)


def _workers(parser: argparse.ArgumentParser, what: str) -> None:
    cpus = os.cpu_count() or 1
    parser.add_argument(
        "--workers",
        type=argtypes.int_in_range(1, cpus),
        default=min(2, cpus),
        help=f"{what}; results do not depend on it (at most {cpus}, the CPUs)",
    )


def _scheduler(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler, tcp://host:port, to run the tasks on "
        "(default: local processes; 'synchronous' runs them one by one in this process)",
    )


def _cars(parser: argparse.ArgumentParser, default: int | None, what: str = "") -> None:
    cars = argtypes.int_in_range(0, argtypes.MAX_CARS)
    parser.add_argument(
        "--lead-cars",
        type=cars,
        default=default,
        help=f"simulated cars queued ahead of the observed car, 0 to {argtypes.MAX_CARS}{what}",
    )
    parser.add_argument(
        "--left-lane-cars",
        type=cars,
        default=default,
        help=f"simulated cars in the left lane, 0 to {argtypes.MAX_CARS}{what}",
    )
