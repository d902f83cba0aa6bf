"""Command-line interface: ``pasmap reproduce ...``, ``pasmap fit``, ``pasmap replay``, ``pasmap data``.

Every command's options are declared here, one function per command (``_occupancy_command`` ...),
with names and limits from :mod:`pasmap.experiments.choices` and :mod:`pasmap.experiments.argtypes`
only: building the parser imports no numerical code, so ``pasmap --help`` and an argument error
answer at once. The experiment module that does the work (its ``run_from_args``) is imported
when the command runs. Adding a command is one function and one line in :func:`build_parser`.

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
  there before is touched);
- a command that writes ends with one line: ``pasmap: results written to /abs/path (a, b, ...)``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from pasmap import __version__
from pasmap.errors import PasmapError
from pasmap.experiments import argtypes, choices

# Names for annotations only: the parser must not pay for importing typing, pathlib or dataclasses.
TYPE_CHECKING = False
if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path
    from typing import NoReturn

    Runner = Callable[[argparse.Namespace], int]
    Subcommands = argparse._SubParsersAction["_Parser"]

__all__ = ["build_parser", "main"]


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


# --- the commands ---------------------------------------------------------------------------------


def _occupancy_command(reproduce: Subcommands) -> None:
    parser = _command(
        reproduce,
        "occupancy",
        "Case 1 (Table I, Figs. 4-6) on the built-in crosswalk simulator",
        "Case 1 of the paper on the built-in crosswalk simulator: fit the people-as-sensors "
        "models on training trials, tune them on validation trials, score the maps of the test "
        "trials (Table I) and draw Figs. 4-6.",
    )
    parser.add_argument(
        "--trials",
        type=argtypes.int_in_range(1, argtypes.MAX_TRIALS),
        default=None,
        help=f"number of simulated trials (default: 1440, the paper's; 60 with --quick; "
        f"at most {argtypes.MAX_TRIALS:,})",
    )
    _seed(parser, "the simulation, the trial split and the k-means fits")
    _out(parser, "results/occupancy")
    parser.add_argument("--quick", action="store_true", help="a small run for a first look (60 trials, about a minute)")
    parser.add_argument(
        "--k",
        type=argtypes.positive_int,
        default=None,
        help="fix the number of actionlets instead of choosing it on validation trials",
    )
    _workers(parser, "processes that map trials")
    _no_progress(parser, "simulation, mapping, k search, tuning")
    _runs(parser, _runner("pasmap.experiments.occupancy"))


def _landmarks_command(reproduce: Subcommands) -> None:
    parser = _command(
        reproduce,
        "landmarks",
        "Case 2 (Table II, Fig. 8) on the JAAD dataset",
        "Case 2 of the paper on the JAAD annotations: infer crosswalks, stop signs and traffic "
        "lights from how the driver acts (Table II, Fig. 8).",
    )
    parser.add_argument("--jaad", type=argtypes.input_path, required=True, help="JAAD annotation zip or folder")
    parser.add_argument(
        "--test-jaad",
        type=argtypes.input_path,
        default=None,
        help="a second JAAD zip or folder to test on (then --jaad is used whole for training)",
    )
    _seed(parser, "the first random video split", 0)
    parser.add_argument(
        "--n-splits", type=argtypes.positive_int, default=5, help="random video splits without --test-jaad"
    )
    parser.add_argument(
        "--train-fraction",
        type=float,
        default=0.2,
        help="fraction of the videos that train, without --test-jaad (0.2 is the paper's)",
    )
    _out(parser, "results/landmarks")
    parser.add_argument(
        "--cache-dir",
        type=argtypes.output_dir,
        default=None,
        help="cache of parsed annotations (default: $XDG_CACHE_HOME/pasmap)",
    )
    parser.add_argument(
        "--selection",
        choices=choices.LANDMARK_SELECTION_CRITERIA,
        default="macro_log_gain",
        help="cross-validation criterion of the extended model",
    )
    parser.add_argument(
        "--samples",
        choices=choices.LANDMARK_SAMPLE_SELECTIONS,
        default="boxes",
        help="one sample per occluded pedestrian box (boxes), or per frame for its tallest "
        "occluded pedestrian (nearest)",
    )
    parser.add_argument("--no-cache", action="store_true", help="neither read nor write the annotation cache")
    parser.add_argument(
        "--quiet",
        "--no-progress",
        dest="quiet",
        action="store_true",
        help="hide the progress bars (annotation loading, video splits)",
    )
    _runs(parser, _runner("pasmap.experiments.landmarks.runner"))


def _dut_command(reproduce: Subcommands) -> None:
    parser = _command(
        reproduce,
        "dut",
        "Case 1 on real drivers: the DUT crosswalk trajectories",
        "Case 1 on real drivers: map what a virtual ego behind each observed car of the DUT "
        "crosswalk clips cannot see, from how that car moves; leave-one-clip-out scores with "
        "bootstrap intervals.",
    )
    parser.add_argument("--dut", type=argtypes.input_path, required=True, help="DUT.zip or its extracted folder")
    _out(parser, "results/dut")
    _seed(parser, "k-means and the bootstrap")
    parser.add_argument(
        "--clips", default=None, help="comma-separated crosswalk clips to use (default: every intersection_* clip)"
    )
    parser.add_argument(
        "--bootstrap",
        type=argtypes.int_in_range(10, choices.DUT_MAX_BOOTSTRAP),
        default=2000,
        help=f"bootstrap resamples, at most {choices.DUT_MAX_BOOTSTRAP:,}",
    )
    parser.add_argument(
        "--placements",
        default=None,
        help=f"comma-separated ego placements, the first is the main one (default: {','.join(choices.DUT_PLACEMENTS)})",
    )
    parser.add_argument(
        "--best-candidates",
        default=None,
        help=f"comma-separated sensor models the per-fold choice of model picks from, or 'none' to "
        f"skip it (default: {','.join(choices.DUT_BEST_CANDIDATES)}; the MLP takes most of "
        f"the run time)",
    )
    _no_progress(parser, "mapping the interactions, the leave-one-clip-out folds")
    _runs(parser, _runner("pasmap.experiments.dut"))


def _online_command(reproduce: Subcommands) -> None:
    parser = _command(
        reproduce,
        "online",
        "the online mapper: one shot vs memory, one vs several drivers, log-odds vs Dempster-Shafer",
        "The online mapper on simulated trials with extra traffic: one-shot against filtered "
        "maps, one driver against all, log-odds against Dempster-Shafer fusion; frame AP and "
        "warning lead time of each.",
    )
    defaults = choices.ONLINE_DEFAULTS
    parser.add_argument(
        "--trials",
        type=argtypes.trial_count,
        default=defaults["n_trials"],
        help=f"simulated trials, at most {argtypes.MAX_TRIALS:,}",
    )
    _seed(parser, "the simulation, the trial split and the k-means fit")
    parser.add_argument("--k", type=argtypes.positive_int, default=defaults["n_actions"], help="number of actionlets")
    _cars(parser, defaults["lead_cars"])
    _out(parser, "results/online")
    _no_progress(parser, "simulation, mapping, online trials")
    _runs(parser, _runner("pasmap.experiments.online"))


def _sensor_models_command(reproduce: Subcommands) -> None:
    parser = _command(
        reproduce,
        "sensor-models",
        "driver sensor models compared: history, k-means/GMM actionlets, learned",
        "Driver sensor models compared on the simulator: how much history, k-means or "
        "Gaussian-mixture actionlets, or a learned classifier; chosen on validation trials, "
        "scored on test trials. Runs its grid on Dask.",
    )
    parser.add_argument(
        "--trials",
        type=argtypes.trial_count,
        default=None,
        help=f"number of simulated trials (default: 1440; 60 with --quick; at most {argtypes.MAX_TRIALS:,})",
    )
    _seed(parser, "the simulation, the trial split and the model fits")
    _out(parser, "results/sensor_models")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler, tcp://host:port (default: a local cluster; "
        "'synchronous' runs without Dask)",
    )
    _workers(parser, "local Dask worker processes")
    parser.add_argument("--quick", action="store_true", help="a small run for a first look (60 trials, small grid)")
    parser.add_argument(
        "--families",
        nargs="+",
        choices=choices.SENSOR_MODEL_FAMILIES,
        default=None,
        help=f"families to compare (default: all, {' '.join(choices.SENSOR_MODEL_FAMILIES)}; "
        f"{choices.SENSOR_MODEL_REFERENCE} is required)",
    )
    parser.add_argument(
        "--target",
        choices=choices.SENSOR_MODEL_TARGETS,
        default="pedestrians",
        help="what the models learn: the pedestrian layer, or occupancy by anything",
    )
    _no_progress(parser, "simulation, mapping, the sensor-model sweep, scoring")
    _runs(parser, _runner("pasmap.experiments.sensor_models"))


def _driving_command(reproduce: Subcommands) -> None:
    parser = _command(
        reproduce,
        "driving",
        "a closed-loop ego plans its speed on the maps: safety and time per policy",
        "A closed-loop ego drives through the crosswalk on the online mapper's maps: one speed "
        "planner fed by each policy's map (oracle, ignore occlusions, phantom, map prior, people as "
        "sensors, the best sensor model), risk threshold chosen on validation trials; collisions, "
        "near misses, time lost and comfort on test trials. Runs its trials on Dask.",
    )
    parser.add_argument(
        "--trials",
        type=argtypes.trial_count,
        default=None,
        help=f"number of simulated trials (default: {choices.DRIVING_DEFAULT_TRIALS}; "
        f"{choices.DRIVING_QUICK_TRIALS} with --quick; at most {argtypes.MAX_TRIALS:,})",
    )
    _seed(parser, "the simulation, the trial split and the model fits")
    _out(parser, "results/driving")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler, tcp://host:port (default: a local cluster; "
        "'synchronous' runs without Dask)",
    )
    _workers(parser, "local Dask worker processes")
    parser.add_argument(
        "--quick", action="store_true", help="a small run for a first look (fewer trials, two risk thresholds)"
    )
    _no_progress(parser, "simulation, model fits, closed-loop trials")
    _runs(parser, _runner("pasmap.experiments.driving"))


def _fit_occupancy_command(fit: Subcommands) -> None:
    parser = _command(
        fit,
        "occupancy",
        "people-as-sensors occupancy model on the simulator",
        "Fit a people-as-sensors occupancy model on simulated trials and save it (JSON and npz) "
        "with its warning thresholds, for pasmap replay or the Python API.",
    )
    parser.add_argument(
        "--trials",
        type=argtypes.trial_count,
        default=200,
        help=f"simulated trials: 20%% fit the model, 10%% fix its warning thresholds (at most {argtypes.MAX_TRIALS:,})",
    )
    _seed(parser, "the simulation, the trial split and the k-means fit")
    parser.add_argument(
        "--model",
        choices=choices.FIT_MODEL_KINDS,
        default="calibrated",
        metavar="KIND",
        help=f"model kind: one of {', '.join(choices.FIT_MODEL_KINDS)}",
    )
    parser.add_argument("--k", type=argtypes.positive_int, default=10, help="number of actionlets")
    _out(parser, None, "model folder to write")
    _no_progress(parser, "simulation, mapping")
    _runs(parser, _runner("pasmap.experiments.fit_occupancy"))


def _replay_command(commands: Subcommands) -> None:
    parser = _command(
        commands,
        "replay",
        "run the online mapper over a trial or DUT clip; MCAP, GIF, JSON",
        "Run the online mapper of a saved model over one simulated trial or one DUT clip and "
        "write a Foxglove MCAP file, an animated GIF and a JSON summary.",
    )
    parser.add_argument("--model", type=argtypes.input_dir, required=True, help="model folder (pasmap fit occupancy)")
    _seed(parser, "the simulated study (default: the model's)", None)
    parser.add_argument(
        "--trial",
        type=argtypes.int_at_least(0),
        default=None,
        help="trial index (default: the first test trial with a pedestrian)",
    )
    parser.add_argument(
        "--trials",
        type=argtypes.int_in_range(1, argtypes.MAX_TRIALS),
        default=None,
        help=f"study size (default: the model's; at most {argtypes.MAX_TRIALS:,})",
    )
    _cars(parser, None, " (default: 0)")
    parser.add_argument("--dut", type=argtypes.input_path, default=None, help="DUT.zip: replay a real clip instead")
    parser.add_argument("--clip", default=None, help="DUT clip name (with --dut)")
    parser.add_argument(
        "--vehicle",
        type=argtypes.int_at_least(0),
        default=None,
        help="which interaction of the clip (with --dut; default: 0)",
    )
    parser.add_argument(
        "--closed-loop",
        action="store_true",
        help="drive a simulated trial with a policy saved by 'pasmap reproduce driving' "
        "(--model results/driving/models/<policy>): MCAP, GIF and JSON of the closed loop",
    )
    _out(parser, None)
    _no_progress(parser, None)
    _runs(parser, _runner("pasmap.experiments.replay"))


def _fetch_command(data: Subcommands) -> None:
    parser = _command(
        data,
        "fetch",
        "download a public dataset's annotations",
        "Download and verify the public JAAD annotations (never the videos); offline, say what "
        "to download and where to put it.",
    )
    parser.add_argument("dataset", choices=["jaad"], help="dataset to download")
    parser.add_argument(
        "--dest", type=argtypes.output_dir, default=None, help="folder for the zip (default: $XDG_DATA_HOME/pasmap)"
    )
    parser.add_argument(
        "--timeout", type=argtypes.positive_float, default=choices.FETCH_TIMEOUT_S, help="network timeout [s]"
    )
    _no_progress(parser, None)
    _runs(parser, _run_fetch)


def _run_fetch(args: argparse.Namespace) -> int:
    from pasmap.datasets import fetch
    from pasmap.experiments.io import report_written

    dest = args.dest if args.dest is not None else fetch.default_data_dir()
    path = fetch.fetch_jaad(dest, timeout_s=args.timeout)
    report_written(path.parent)
    return 0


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
        from pasmap.experiments.interrupt import exit_on_interrupt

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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
