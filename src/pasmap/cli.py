"""Command-line interface: ``pasmap reproduce ...`` and ``pasmap data ...``.

Each experiment module owns its own arguments (``add_arguments``) and entry point
(``run_from_args``); this module dispatches, holds the conventions every command shares, and turns
user errors into one-line messages:

- ``--no-progress`` silences progress bars on every command;
- integer options that the commands share (``--seed``, ``--n-splits``, ``--timeout``) are
  range-checked when parsed; a config error that starts with an option's name (``train_fraction
  must be ...``) is reported under the option (``--train-fraction: ...``);
- paths are checked before any work starts: inputs (``--jaad``, ``--test-jaad``, ``--dut``, and
  any option typed :func:`~pasmap.experiments.argtypes.input_path`) must exist, input folders
  (``input_dir``: ``replay --model``) must be folders, output folders (``--out``, ``--cache-dir``,
  ``--dest``, ``output_dir``) must be folders, or creatable, and writable;
- a :class:`~pasmap.errors.PasmapError` (or an ``OSError``) raised later ends in one line on
  stderr and exit status 2; output folders the command created and left empty are removed again,
  so a rejected command leaves nothing behind.

Experiment modules are imported lazily so that ``pasmap --help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from pasmap import __version__
from pasmap.errors import PasmapError
from pasmap.experiments import argtypes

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


def _driving() -> object:
    from pasmap.experiments import driving

    return driving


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
    "driving": (_driving, "a closed-loop ego plans its speed on the maps: safety and time per policy"),
}

#: Checked types for options that a module declares with a plain ``int``/``float`` (by dest).
#: (``--train-fraction`` is left to the landmark config, whose one-line message names it.)
_CHECKED_TYPES: dict[str, Callable[[str], object]] = {
    "seed": argtypes.seed,
    "n_splits": argtypes.int_in_range(1, 1000),
    "timeout": argtypes.positive_float,
}
#: Options declared ``type=Path`` that name data that must exist (a file or a folder).
_INPUT_PATHS = ("jaad", "test_jaad", "dut")
#: Options declared ``type=Path`` that name folders a command writes into (created if missing).
_OUTPUT_DIRS = ("out", "cache_dir", "dest")


def build_parser() -> argparse.ArgumentParser:
    """Build the full argument parser (experiment modules add their own options)."""
    parser = argparse.ArgumentParser(
        prog="pasmap",
        description="People as sensors: impute occluded map regions from other drivers' actions.",
    )
    parser.add_argument("--version", action="version", version=f"pasmap {__version__}")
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

        parser.set_defaults(_run=unavailable, _options={})
        return
    module.add_arguments(parser)  # type: ignore[attr-defined]
    _harmonise(parser)
    options = {
        action.dest: max(action.option_strings, key=len)
        for action in parser._actions
        if action.option_strings
    }
    paths = {
        action.dest: argtypes.PATH_TYPES[action.type]  # type: ignore[index]
        for action in parser._actions
        if action.type in argtypes.PATH_TYPES
    }
    parser.set_defaults(_run=module.run_from_args, _options=options, _paths=paths)  # type: ignore[attr-defined]


def _harmonise(parser: argparse.ArgumentParser) -> None:
    """The conventions every command shares, applied to the options a module declared."""
    by_option = {option: action for action in parser._actions for option in action.option_strings}
    if "--no-progress" not in by_option:
        quiet = by_option.get("--quiet")
        if quiet is not None:
            parser.add_argument("--no-progress", dest=quiet.dest, action="store_true",
                                help="hide progress bars (same as --quiet)")
        else:
            parser.add_argument("--no-progress", action="store_true",
                                help="hide progress bars (accepted by every command; this one has none)")
    for action in parser._actions:
        if action.dest in _CHECKED_TYPES and action.type in (int, float):
            action.type = _CHECKED_TYPES[action.dest]
        elif action.type is Path and action.dest in _INPUT_PATHS:
            action.type = argtypes.input_path
        elif action.type is Path and action.dest in _OUTPUT_DIRS:
            action.type = argtypes.output_dir


def _check_paths(args: argparse.Namespace) -> list[Path]:
    """Check path options before any work; returns the folders that do not exist yet.

    Raises
    ------
    PasmapError
        Naming the option, for a missing input, or an output folder that is a file, lies under
        a file or cannot be created.
    """
    options: dict[str, str] = getattr(args, "_options", {})
    kinds: dict[str, str] = getattr(args, "_paths", {})
    for dest, kind in kinds.items():
        path = getattr(args, dest, None)
        if path is None or kind == "output":
            continue
        if not Path(path).exists():
            raise PasmapError(f"{options.get(dest, dest)} {path}: no such file or folder")
        if kind == "input folder" and not Path(path).is_dir():
            raise PasmapError(f"{options.get(dest, dest)} {path}: not a folder")
    missing: list[Path] = []
    for dest in (dest for dest, kind in kinds.items() if kind == "output"):
        path = getattr(args, dest, None)
        if path is None:
            continue
        option = options.get(dest, dest)
        out = Path(path)
        if out.exists():
            if not out.is_dir():
                raise PasmapError(f"{option} {out}: exists and is not a folder")
            existing = out
        else:
            existing = out.absolute().parent
            while not existing.exists():
                existing = existing.parent
            if not existing.is_dir():
                raise PasmapError(f"{option} {out}: {existing} is a file, not a folder")
            chain = out.absolute()
            while chain != existing:
                missing.append(chain)
                chain = chain.parent
        try:  # the honest test of writability (os.access says yes to root everywhere)
            os.rmdir(tempfile.mkdtemp(prefix=".pasmap-check-", dir=existing))
        except OSError as error:
            raise PasmapError(f"{option} {out}: cannot write in {existing}: {error.strerror}") from None
    return missing


def _remove_if_empty(folders: list[Path]) -> None:
    """Remove folders this command created, deepest first, when they are still empty."""
    for folder in sorted(set(folders), key=lambda p: len(p.parts), reverse=True):
        try:
            folder.rmdir()  # fails, and keeps the folder, unless it is empty
        except OSError:
            pass


def _under_option(message: str, options: dict[str, str]) -> str:
    """``"train_fraction must ..."`` -> ``"--train-fraction: train_fraction must ..."``."""
    for dest, option in options.items():
        if message.startswith(f"{dest} ") and not message.startswith(option):
            return f"{option}: {message}"
    return message


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit status (2 for a user error, with one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    created: list[Path] = []
    try:
        created = _check_paths(args)
        return int(args._run(args) or 0)
    except PasmapError as error:
        _remove_if_empty(created)
        print(f"pasmap: error: {_under_option(str(error), getattr(args, '_options', {}))}", file=sys.stderr)
        return 2
    except OSError as error:
        _remove_if_empty(created)
        where = f"{error.filename}: " if error.filename else ""
        print(f"pasmap: error: {where}{error.strerror or error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pasmap: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
