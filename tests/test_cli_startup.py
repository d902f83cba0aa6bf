"""The parser stays light and speaks one way: imports, help texts, error lines, names in sync.

No timing here (that is ``benchmarks/bench_cli_startup.py``): what keeps ``pasmap --help`` fast
is that building and running the parser imports none of the numerical packages, checked in a
fresh interpreter through ``sys.modules``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pasmap.cli import build_parser
from pasmap.experiments import argtypes, choices

REPO = Path(__file__).resolve().parents[1]

#: Packages the parser must not import (each costs from tens of milliseconds to seconds).
HEAVY = (
    "numpy",
    "scipy",
    "sklearn",
    "matplotlib",
    "dask",
    "distributed",
    "pandas",
    "tqdm",
    "lxml",
    "filterpy",
    "threadpoolctl",
    "mcap",
    "foxglove",
    "PIL",
    "psutil",
    "defusedxml",
)

_PROBE = """
import json, sys
from pasmap.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(json.dumps(sorted(sys.modules)))
"""


def _modules_after(argv: list[str]) -> set[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, check=False, cwd=REPO, env=env
    )
    assert done.returncode == 0, done.stderr
    return set(json.loads(done.stdout.splitlines()[-1]))


@pytest.mark.parametrize(
    "argv",
    [
        ["--help"],
        ["reproduce", "occupancy", "--help"],
        ["reproduce", "sensor-models", "--help"],
        ["replay", "--help"],
        ["reproduce", "occupancy", "--seed", "-1"],
        ["reproduce", "dut", "--bootstrap", "3", "--dut", "x"],
        ["fit", "occupancy", "--model", "nope", "--out", "x"],
        ["nonsense"],
    ],
)
def test_the_parser_imports_no_heavy_package(argv):
    loaded = _modules_after(argv)
    heavy = sorted(m for m in loaded if m.split(".")[0] in HEAVY)
    assert not heavy, f"pasmap {' '.join(argv)} imported {heavy[:8]}"
    experiments = sorted(
        m
        for m in loaded
        if m.startswith("pasmap.")
        and m
        not in {
            "pasmap.cli",
            "pasmap.cli_commands",
            "pasmap.cli_options",
            "pasmap.errors",
            "pasmap.experiments",
            "pasmap.experiments.argtypes",
            "pasmap.experiments.choices",
        }
    )
    assert not experiments, experiments


def test_the_probe_sees_heavy_imports():
    """The check above can fail: importing an experiment module is seen."""
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    probe = "import json, sys; import pasmap.experiments.occupancy; print(json.dumps(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, env=env)
    assert "sklearn" in json.loads(done.stdout)


def _leaves(parser: argparse.ArgumentParser, words: tuple[str, ...] = ()) -> dict[str, argparse.ArgumentParser]:
    subparsers = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subparsers:
        return {" ".join(words): parser}
    found: dict[str, argparse.ArgumentParser] = {}
    for action in subparsers:
        for word, sub in action.choices.items():
            found.update(_leaves(sub, (*words, word)))
    return found


def test_every_command_and_option_is_described_with_its_default():
    for command, parser in _leaves(build_parser()).items():
        assert parser.description and len(parser.description) > 30, command
        text = parser.format_help()
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help and len(action.help) > 8, (command, action.option_strings or action.dest)
            default = action.default
            if default not in (None, False) and action.option_strings:
                shown = parser._get_formatter()._get_help_string(action) % {"default": default}
                assert "default" in shown and str(default) in shown.replace("\n", " "), (command, action.option_strings)
        assert "--seed" not in text or "random seed of" in text, command


def test_no_progress_says_what_it_hides():
    """Commands with progress bars name them; the others say they have none."""
    without = {"replay", "data fetch"}
    for command, parser in _leaves(build_parser()).items():
        (action,) = [a for a in parser._actions if "--no-progress" in a.option_strings]
        if command in without or command.startswith("plot "):
            assert "no progress bar" in action.help, command
        else:
            assert action.help.startswith("hide the progress bars ("), command


def test_argument_errors_are_one_line_in_the_cli_style():
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    for argv in (["reproduce", "occupancy", "--seed", "-1"], ["reproduce"], ["replay", "--out", "x"], ["bogus"]):
        done = subprocess.run(
            [sys.executable, "-m", "pasmap", *argv], capture_output=True, text=True, check=False, cwd=REPO, env=env
        )
        assert done.returncode == 2, argv
        assert done.stdout == ""
        lines = done.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("pasmap: error: ") and "--help" in lines[0], (argv, lines)


def test_names_offered_by_the_parser_are_the_experiments_own():
    """choices.py repeats names so the parser need not import the experiments; they must agree."""
    from pasmap.datasets import fetch
    from pasmap.experiments import fit_occupancy, online, sensor_models
    from pasmap.experiments.dut import config as dut
    from pasmap.experiments.landmarks import config as landmarks
    from pasmap.variants import FAMILIES

    assert choices.SENSOR_MODEL_FAMILIES == FAMILIES
    assert choices.SENSOR_MODEL_REFERENCE == sensor_models.REFERENCE
    assert choices.SENSOR_MODEL_TARGETS == sensor_models.TARGETS
    assert choices.LANDMARK_SELECTION_CRITERIA == landmarks.SELECTION_CRITERIA
    assert choices.LANDMARK_SAMPLE_SELECTIONS == landmarks.SAMPLE_SELECTIONS
    assert choices.DUT_PLACEMENTS == tuple(p.name for p in dut.default_placements())
    assert choices.DUT_BEST_CANDIDATES == tuple(dut.BEST_CANDIDATES)
    assert choices.DUT_MAX_BOOTSTRAP == dut.MAX_BOOTSTRAP
    assert choices.FIT_MODEL_KINDS == tuple(sorted(fit_occupancy.MODEL_KINDS))
    assert choices.FETCH_TIMEOUT_S == fetch._TIMEOUT_S
    assert argtypes.MAX_CARS == online.MAX_CARS
    config = online.OnlineExperimentConfig()
    assert choices.ONLINE_DEFAULTS == {name: getattr(config, name) for name in choices.ONLINE_DEFAULTS}
    from pasmap.experiments.driving.config import DrivingConfig, quick_config

    assert choices.DRIVING_DEFAULT_TRIALS == DrivingConfig().n_trials
    assert choices.DRIVING_QUICK_TRIALS == quick_config().n_trials
