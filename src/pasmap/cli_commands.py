"""One function per ``pasmap`` command: its options, from :mod:`pasmap.experiments.choices` and
:mod:`pasmap.experiments.argtypes` only, and the module that runs it (imported when it runs).

Adding a command is one function here and one line in :func:`pasmap.cli.build_parser`.
"""

from __future__ import annotations

import argparse

from pasmap.cli_options import (
    _cars,
    _command,
    _no_progress,
    _out,
    _runner,
    _runs,
    _scheduler,
    _seed,
    _workers,
)
from pasmap.experiments import argtypes, choices

TYPE_CHECKING = False
if TYPE_CHECKING:
    from pasmap.cli_options import Subcommands

__all__: list[str] = []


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
    parser.add_argument(
        "--quick", action="store_true", help="a small run for a first look (60 trials, about 15 s on two cores)"
    )
    parser.add_argument(
        "--k",
        type=argtypes.positive_int,
        default=None,
        help="fix the number of actionlets instead of choosing it on validation trials",
    )
    _scheduler(parser)
    _workers(parser, "local processes that map trials")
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
    _scheduler(parser)
    _workers(parser, "local processes that map the placements and run the outer folds")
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
    _scheduler(parser)
    _workers(parser, "local worker processes")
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
    _scheduler(parser)
    _workers(parser, "local worker processes")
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


def _plot_command(plot: Subcommands) -> None:
    for study, module in choices.PLOT_STUDIES.items():
        folder = f"results/{module}"
        parser = _command(
            plot,
            study,
            f"redraw the figures of reproduce {study} from its saved results",
            f"Redraw every figure of `pasmap reproduce {study}` from the files it saved (no refit, no "
            "simulation): the figures' data are read from --from and the PNGs written to --out.",
        )
        parser.add_argument(
            "--from",
            dest="source",
            type=argtypes.input_dir,
            default=folder,
            help=f"results folder of a finished `pasmap reproduce {study}` run",
        )
        parser.add_argument(
            "--out",
            type=argtypes.output_dir,
            default=None,
            help="folder the figures are written to (created if missing; default: the --from folder)",
        )
        _no_progress(parser, None)
        _runs(parser, _runner("pasmap.experiments.plotting"))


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
