"""Command-line interface: ``pasmap reproduce ...``, ``pasmap fit``, ``pasmap replay``, ``pasmap plot``, ``pasmap data``.

Every command's options are declared in :mod:`pasmap.cli_commands`, one function per command
(``_occupancy_command`` ...), from the shared blocks of :mod:`pasmap.cli_options`, with names and
limits from :mod:`pasmap.experiments.choices` and :mod:`pasmap.experiments.argtypes` only:
building the parser imports no numerical code, so ``pasmap --help`` and an argument error answer
at once. The experiment module that does the work (its ``run_from_args``) is imported when the
command runs. This module assembles the parser (:func:`build_parser`) and runs a command
(:func:`main`): path checks first, one-line errors, clean-up after an error or Ctrl-C. Adding a
command is one function in :mod:`pasmap.cli_commands` and one line in :func:`build_parser`.

Conventions every command shares:

- help shows each option's default; ``--no-progress`` is accepted everywhere and says what it hides;
- an error is one line, ``pasmap: error: ...``, exit status 2: argument errors, a
  :class:`~pasmap.errors.PasmapError` or an ``OSError`` found later; a config error that starts
  with an option's name (``train_fraction must be ...``) is reported under the option
  (``--train-fraction: ...``);
- paths are checked before any work starts: inputs (options typed
  :func:`~pasmap.experiments.argtypes.input_path` / ``input_dir``) must exist, output folders
  (``output_dir``) must be folders, or creatable, and writable; output folders the command
  created and left empty are removed after an error;
- Ctrl-C ends with one line, ``pasmap: interrupted``, and exit status 130, with no worker process
  left (:mod:`pasmap.experiments.interrupt`); output folders the interrupted run created are
  removed, and so is whatever it added to an output folder that existed before (nothing that was
  there before is touched); a run that is stopped and continued (Ctrl-Z then ``fg``, a debugger
  or a sampling profiler) goes on;
- a command that writes ends with one line: ``pasmap: results written to /abs/path (a, b, ...)``.
"""

from __future__ import annotations

import argparse
import os
import sys

from pasmap import __version__
from pasmap.cli_commands import (
    _driving_command,
    _dut_command,
    _fetch_command,
    _fit_occupancy_command,
    _landmarks_command,
    _occupancy_command,
    _online_command,
    _plot_command,
    _replay_command,
    _sensor_models_command,
)
from pasmap.cli_options import _HelpFormatter, _Parser
from pasmap.errors import PasmapError

# Names for annotations only: the parser must not pay for importing typing, pathlib or dataclasses.
TYPE_CHECKING = False
if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """Build the full argument parser; it imports no experiment module."""
    parser = _Parser(
        prog="pasmap",
        formatter_class=_HelpFormatter,
        description="People as sensors: impute occluded map regions from other drivers' actions.",
    )
    parser.add_argument("--version", action="version", version=f"pasmap {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    reproduce = commands.add_parser(
        "reproduce",
        help="reproduce a table or figure of the paper, or a study beyond it",
        description="Reproduce a table or figure of the paper, or a study beyond it.",
        formatter_class=_HelpFormatter,
    )
    studies = reproduce.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    _occupancy_command(studies)
    _landmarks_command(studies)
    _dut_command(studies)
    _online_command(studies)
    _sensor_models_command(studies)
    _driving_command(studies)

    fit = commands.add_parser(
        "fit", help="fit and save a model", description="Fit and save a model.", formatter_class=_HelpFormatter
    )
    _fit_occupancy_command(fit.add_subparsers(dest="fit_command", required=True, metavar="MODEL"))
    _replay_command(commands)
    plot = commands.add_parser(
        "plot",
        help="redraw a study's figures from its saved results",
        description="Redraw a study's figures from its saved results.",
        formatter_class=_HelpFormatter,
    )
    _plot_command(plot.add_subparsers(dest="study", required=True, metavar="STUDY"))
    data = commands.add_parser(
        "data", help="dataset utilities", description="Dataset utilities.", formatter_class=_HelpFormatter
    )
    _fetch_command(data.add_subparsers(dest="data_command", required=True, metavar="ACTION"))
    return parser


# --- paths: checked before the work, cleaned after an error or an interrupt ------------------------


class _OutputFolder:
    """An output folder as it was before the command ran (a plain class: no dataclasses import).

    Attributes
    ----------
    path : Path
        The folder (absolute).
    created : tuple of Path
        Folders of ``path``'s chain that did not exist (and that the command may create), deepest first.
    entries : frozenset of str
        Names in ``path`` before the run (empty when it did not exist).
    """

    __slots__ = ("created", "entries", "path")

    def __init__(self, path: Path, created: tuple[Path, ...], entries: frozenset[str]) -> None:
        self.path, self.created, self.entries = path, created, entries


def _check_paths(args: argparse.Namespace) -> list[_OutputFolder]:
    """Check path options before any work; returns the output folders as they are now.

    Raises
    ------
    PasmapError
        Naming the option, for a missing input, or an output folder that is a file, lies under
        a file or cannot be created.
    """
    import tempfile
    from pathlib import Path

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
    outputs: list[_OutputFolder] = []
    for dest in (dest for dest, kind in kinds.items() if kind == "output"):
        path = getattr(args, dest, None)
        if path is None:
            continue
        option = options.get(dest, dest)
        out = Path(path).absolute()
        missing: list[Path] = []
        if out.exists():
            if not out.is_dir():
                raise PasmapError(f"{option} {path}: exists and is not a folder")
            existing = out
        else:
            existing = out.parent
            while not existing.exists():
                existing = existing.parent
            if not existing.is_dir():
                raise PasmapError(f"{option} {path}: {existing} is a file, not a folder")
            chain = out
            while chain != existing:
                missing.append(chain)
                chain = chain.parent
        try:  # the honest test of writability (os.access says yes to root everywhere)
            os.rmdir(tempfile.mkdtemp(prefix=".pasmap-check-", dir=existing))
        except OSError as error:
            raise PasmapError(f"{option} {path}: cannot write in {existing}: {error.strerror}") from None
        entries = frozenset(os.listdir(out)) if not missing else frozenset()
        outputs.append(_OutputFolder(out, tuple(missing), entries))
    return outputs


def _remove_if_empty(outputs: list[_OutputFolder]) -> None:
    """After an error: remove folders this command created, deepest first, when they are still empty."""
    created = {folder for output in outputs for folder in output.created}
    for folder in sorted(created, key=lambda p: len(p.parts), reverse=True):
        try:
            folder.rmdir()  # fails, and keeps the folder, unless it is empty
        except OSError:
            pass


def _remove_partial(outputs: list[_OutputFolder]) -> None:
    """After an interrupt: remove what the run added; nothing that was there before.

    A folder the run created goes with its content; in a folder that existed, only the entries
    that were not there before go.
    """
    import shutil

    for output in outputs:
        if output.created:
            top = output.created[-1]
            if top.is_dir():
                shutil.rmtree(top, ignore_errors=True)
        elif output.path.is_dir():
            for name in set(os.listdir(output.path)) - output.entries:
                entry = output.path / name
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry, ignore_errors=True)
                else:
                    entry.unlink(missing_ok=True)


def _under_option(message: str, options: dict[str, str]) -> str:
    """``"train_fraction must ..."`` -> ``"--train-fraction: train_fraction must ..."``."""
    for dest, option in options.items():
        if message.startswith(f"{dest} ") and not message.startswith(option):
            return f"{option}: {message}"
    return message


def _fail(message: str) -> int:
    from pasmap.experiments.interrupt import close_progress_bars

    close_progress_bars()
    print(f"pasmap: error: {message}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit status (2 for a user error, 130 for Ctrl-C)."""
    # OpenMP threads (k-means) sleep instead of spinning while they wait: the same threads and
    # results, many times faster when other processes share the cores. Read when OpenMP loads,
    # which is after this (the experiment modules are imported when a command runs).
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    args = build_parser().parse_args(argv)
    outputs: list[_OutputFolder] = []
    try:
        outputs = _check_paths(args)
        from pasmap.allocator import keep_freed_memory
        from pasmap.experiments.interrupt import exit_on_interrupt

        keep_freed_memory()  # mid-sized arrays reused from the heap, not mapped anew each time

        with exit_on_interrupt(lambda: _remove_partial(outputs)):
            return int(args._run(args) or 0)
    except PasmapError as error:
        _remove_if_empty(outputs)
        return _fail(_under_option(str(error), getattr(args, "_options", {})))
    except OSError as error:
        _remove_if_empty(outputs)
        where = f"{error.filename}: " if error.filename else ""
        return _fail(f"{where}{error.strerror or error}")
    except KeyboardInterrupt:
        from pasmap.experiments.interrupt import handle_keyboard_interrupt

        return handle_keyboard_interrupt(lambda: _remove_partial(outputs))
