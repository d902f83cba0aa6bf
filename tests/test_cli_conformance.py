"""One conformance check over every command of the CLI (as HighwayEnv runs one over every env).

For every subcommand and every option, bad values (negative, zero, too large, the wrong type, a
missing path, an unwritable ``--out``, a file where a folder is expected) must end with a non-zero
exit, a message naming the option, no traceback and nothing written. The experiments' work
functions are replaced by ones that fail the test, so each check shows that validation fires
before any work starts; everything runs in-process and takes about a second.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pasmap import __version__
from pasmap.cli import build_parser, main
from pasmap.experiments.argtypes import MAX_SEED, MAX_TRIALS
from pasmap.experiments.choices import PLOT_STUDIES

REPO = Path(__file__).resolve().parents[1]

#: Command -> the argv that selects it, and the options it needs to get as far as validation.
COMMANDS: dict[str, tuple[list[str], list[str]]] = {
    "reproduce occupancy": (["reproduce", "occupancy"], []),
    "reproduce landmarks": (["reproduce", "landmarks"], ["--jaad", "{data}"]),
    "reproduce dut": (["reproduce", "dut"], ["--dut", "{data}"]),
    "reproduce online": (["reproduce", "online"], []),
    "reproduce sensor-models": (["reproduce", "sensor-models"], []),
    "reproduce driving": (["reproduce", "driving"], []),
    "data fetch": (["data", "fetch", "jaad"], []),
    "fit occupancy": (["fit", "occupancy"], ["--out", "{new}"]),
    "replay": (["replay"], ["--model", "{model}", "--out", "{new}"]),
    **{f"plot {study}": (["plot", study], ["--from", "{root}"]) for study in PLOT_STUDIES},
}

#: Options whose bad values are not a value (flags) or cannot be bad (help).
FLAGS = {"--help", "--quick", "--no-progress", "--quiet", "--no-cache"}

#: Placeholders (see ``_fill``): {file} an existing file, {missing} a path that does not exist,
#: {under_file} a path below a file, {unwritable} a folder that cannot be created, {new} a folder
#: that does not exist yet, {model} a saved model (20 trials, seed 0), {broken_model} a folder
#: with a damaged model.json, {root} the sandbox itself (a folder without a model),
#: {closed_port} a local TCP port nothing listens on.
OUTPUT_BAD = ["{file}", "{under_file}", "{unwritable}", ""]
SEED_BAD = ["-1", "4294967296", "abc", "1.5"]
TRIALS_BAD = ["-5", "0", "5", "10", "14401", "1000000000", "abc", "1.5", ""]  # 10: no test trials
CARS_BAD = ["-1", "6", "1000", "x", ""]
#: Replay options that choose a simulated trial cannot go with a DUT clip.
WITH_DUT = ["--dut", "{data}", "--clip", "intersection_01"]

#: (command, option, bad values); values may need other options (given as a list).
BAD: list[tuple[str, str, list[str | list[str]]]] = [
    ("reproduce occupancy", "--trials", ["-5", "0", "5", "10", "14401", "1000000000", "abc", "1.5", ""]),
    ("reproduce occupancy", "--seed", SEED_BAD),
    ("reproduce occupancy", "--k", ["0", "-3", "x", ["--quick", "--k", "100000"], ["--trials", "11", "--k", "2000"]]),
    ("reproduce occupancy", "--workers", ["0", "-1", "100000", "two"]),
    ("reproduce occupancy", "--out", OUTPUT_BAD),
    ("reproduce landmarks", "--jaad", ["{missing}", ""]),
    ("reproduce landmarks", "--test-jaad", ["{missing}", ""]),
    ("reproduce landmarks", "--seed", SEED_BAD),
    ("reproduce landmarks", "--n-splits", ["0", "-2", "many"]),  # no upper bound: the landmarks module allows any count
    ("reproduce landmarks", "--train-fraction", ["0", "1", "-0.5", "1.5", "nan", "inf", "x"]),
    ("reproduce landmarks", "--out", OUTPUT_BAD),
    ("reproduce landmarks", "--cache-dir", OUTPUT_BAD),
    ("reproduce landmarks", "--selection", ["best", ""]),
    ("reproduce landmarks", "--samples", ["all", ""]),
    ("reproduce dut", "--dut", ["{missing}", ""]),
    ("reproduce dut", "--seed", SEED_BAD),
    ("reproduce dut", "--clips", [["--clips", "intersection_01,intersection_01"]]),
    ("reproduce dut", "--bootstrap", ["0", "-10", "9", "1000000000", "lots"]),
    ("reproduce dut", "--placements", ["nowhere", ",", "behind_10m,behind_10m"]),
    ("reproduce dut", "--best-candidates", ["svm", ",", "kmeans,kmeans", ""]),
    ("reproduce dut", "--out", OUTPUT_BAD),
    ("reproduce dut", "--workers", ["0", "-1", "100000", "two"]),
    (
        "reproduce dut",
        "--scheduler",
        ["", "::::", "tcp://", "http://host:8786", "127.0.0.1:port", "tcp://127.0.0.1:{closed_port}"],
    ),
    ("reproduce online", "--trials", TRIALS_BAD),
    ("reproduce online", "--seed", SEED_BAD),
    ("reproduce online", "--k", ["0", "-3", "x", "100000", ["--trials", "11", "--k", "2000"]]),
    ("reproduce online", "--lead-cars", CARS_BAD),
    ("reproduce online", "--left-lane-cars", CARS_BAD),
    ("reproduce online", "--out", OUTPUT_BAD),
    ("reproduce sensor-models", "--trials", TRIALS_BAD),
    ("reproduce sensor-models", "--seed", SEED_BAD),
    ("reproduce sensor-models", "--out", OUTPUT_BAD),
    (
        "reproduce sensor-models",
        "--scheduler",
        [
            "",
            "::::",
            "tcp://",
            "tcp://:8786",
            "http://host:8786",
            "127.0.0.1",
            "127.0.0.1:99999",
            "127.0.0.1:port",
            "tcp://127.0.0.1:8786/x",
            "tcp://127.0.0.1:{closed_port}",
        ],
    ),
    ("reproduce sensor-models", "--workers", ["0", "-1", "100000", "two"]),
    (
        "reproduce sensor-models",
        "--families",
        ["bogus", ["--families", "gmm"], ["--families", "kmeans", "kmeans", "distance_only"]],
    ),
    ("reproduce sensor-models", "--target", ["anything", ""]),
    ("reproduce driving", "--trials", TRIALS_BAD),
    ("reproduce driving", "--seed", SEED_BAD),
    ("reproduce driving", "--out", OUTPUT_BAD),
    (
        "reproduce driving",
        "--scheduler",
        ["", "::::", "tcp://", "http://host:8786", "127.0.0.1:port", "tcp://127.0.0.1:{closed_port}"],
    ),
    ("reproduce driving", "--workers", ["0", "-1", "100000", "two"]),
    (
        "reproduce occupancy",
        "--scheduler",
        ["", "::::", "tcp://", "http://host:8786", "127.0.0.1:port", "tcp://127.0.0.1:{closed_port}"],
    ),
    ("data fetch", "dataset", [["data", "fetch", "pets"]]),
    *[(f"plot {study}", "--from", ["{missing}", "{file}", ""]) for study in PLOT_STUDIES],
    *[(f"plot {study}", "--out", OUTPUT_BAD) for study in PLOT_STUDIES],
    ("data fetch", "--timeout", ["0", "-1", "nan", "inf", "soon"]),
    ("data fetch", "--dest", OUTPUT_BAD),
    ("fit occupancy", "--trials", TRIALS_BAD),
    ("fit occupancy", "--seed", SEED_BAD),
    ("fit occupancy", "--model", ["nope", "", "{model}"]),
    ("fit occupancy", "--k", ["0", "-3", "x", "100000", ["--trials", "11", "--k", "2000"]]),
    ("fit occupancy", "--out", OUTPUT_BAD),
    ("replay", "--model", ["{missing}", "{file}", "{root}", "{broken_model}", ""]),
    ("replay", "--seed", [*SEED_BAD, [*WITH_DUT, "--seed", "0"]]),
    (
        "replay",
        "--trial",
        ["-1", "x", "20", "1000000000", ["--trials", "3", "--trial", "5"], [*WITH_DUT, "--trial", "0"]],
    ),
    ("replay", "--trials", ["0", "-1", "14401", "x", "", [*WITH_DUT, "--trials", "20"]]),
    ("replay", "--lead-cars", [*CARS_BAD, [*WITH_DUT, "--lead-cars", "1"]]),
    ("replay", "--left-lane-cars", [*CARS_BAD, [*WITH_DUT, "--left-lane-cars", "1"]]),
    ("replay", "--dut", ["{missing}", "", ["--dut", "{data}"]]),
    ("replay", "--clip", [["--clip", "intersection_01"], ["--dut", "{data}", "--clip", ""]]),
    (
        "replay",
        "--vehicle",
        ["-1", "x", ["--vehicle", "0"], ["--dut", "{data}", "--clip", "intersection_01", "--vehicle", "-2"]],
    ),
    ("replay", "--out", OUTPUT_BAD),
    ("replay", "--closed-loop", [["--closed-loop"], [*WITH_DUT, "--closed-loop"]]),
]


@pytest.fixture(scope="module")
def saved_model(tmp_path_factory):
    """A small fitted model saved as ``pasmap fit occupancy`` would (a 20-trial study, seed 0)."""
    import numpy as np

    from pasmap.imputation import ImputationConfig, PeopleAsSensors

    rng = np.random.default_rng(0)
    model = PeopleAsSensors(ImputationConfig(n_actions=2)).fit(rng.normal(size=(40, 4)), rng.random((40, 3, 3)) < 0.3)
    return model.save(tmp_path_factory.mktemp("saved") / "model", extra={"study": {"n_trials": 20, "seed": 0}})


def _closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])  # closed again when the block ends


@pytest.fixture
def sandbox(tmp_path, monkeypatch, saved_model):
    """A working folder with a data file, a file and a model; the commands' work fails the test."""
    from pasmap.datasets import fetch
    from pasmap.experiments import dut, fit_occupancy, occupancy, online, replay, sensor_models
    from pasmap.experiments.driving import replay as driving_replay
    from pasmap.experiments.driving import runner as driving
    from pasmap.experiments.landmarks import runner as landmarks
    from pasmap.experiments.occupancy import runner as occupancy_runner
    from pasmap.experiments.online import runner as online_runner
    from pasmap.experiments.sensor_models import runner as sensor_models_runner

    def work_started(*_args, **_kwargs):
        raise AssertionError("validation did not stop the command before work started")

    for module, names in [
        (occupancy, ["run"]),
        (occupancy_runner, ["run", "simulate_study_on_engine"]),
        (landmarks, ["load_jaad", "run_landmarks"]),
        (dut, ["run"]),
        (fetch, ["fetch_jaad"]),
        (online, ["run"]),
        (online_runner, ["run", "simulate_study"]),
        (sensor_models, ["run"]),
        (sensor_models_runner, ["run", "simulate_study", "run_tasks"]),
        (fit_occupancy, ["fit_and_save", "simulate_study"]),
        (replay, ["replay", "_dut_episode", "simulate_study"]),
        (driving, ["run", "simulate_study", "run_tasks"]),
        (driving_replay, ["replay_closed_loop", "simulate_closed_loop"]),
    ]:
        for name in names:
            monkeypatch.setattr(module, name, work_started)
    (tmp_path / "data.zip").write_bytes(b"not read before validation")
    (tmp_path / "a_file").write_text("x")
    shutil.copytree(saved_model, tmp_path / "model")
    (tmp_path / "broken_model").mkdir()
    (tmp_path / "broken_model" / "model.json").write_text("{not json")
    monkeypatch.chdir(tmp_path)  # default --out folders would land here
    return tmp_path


def _fill(text: str, root: Path) -> str:
    """Replace placeholders; any other text (drawn values too) is passed as it is."""
    places = {
        "{data}": root / "data.zip",
        "{file}": root / "a_file",
        "{missing}": root / "missing.zip",
        "{under_file}": root / "a_file" / "out",
        "{unwritable}": "/sys/pasmap-out",
        "{new}": root / "new",
        "{model}": root / "model",
        "{broken_model}": root / "broken_model",
        "{root}": root,
    }
    if "{closed_port}" in text:
        text = text.replace("{closed_port}", str(_closed_port()))
    return str(places.get(text, text))


def _argv(command: str, option: str, value: str | list[str], root: Path) -> list[str]:
    prefix, required = COMMANDS[command]
    if isinstance(value, list):
        if value[0] in ("reproduce", "data"):
            return [_fill(v, root) for v in value]
        extra = value
    else:
        extra = [option, value]
    if option in required:  # the bad value replaces the option's required one
        at = required.index(option)
        required = required[:at] + required[at + 2 :]
    return [*prefix, *[_fill(v, root) for v in required], *[_fill(v, root) for v in extra]]


def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _run(argv: list[str], capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's usage errors
        code = stop.code if isinstance(stop.code, int) else 1
    captured = capsys.readouterr()
    return code, captured.out + captured.err


CASES = [(command, option, value) for command, option, values in BAD for value in values]


@pytest.mark.parametrize(("command", "option", "value"), CASES, ids=[f"{c}{o}={v}" for c, o, v in CASES])
def test_bad_value_is_refused_cleanly(sandbox, capsys, command, option, value):
    argv = _argv(command, option, value, sandbox)
    before = _listing(sandbox)
    code, output = _run(argv, capsys)
    assert code == 2, (argv, output)
    errors = [line for line in output.splitlines() if "error:" in line]  # argparse adds its usage lines
    assert len(errors) == 1 and option in errors[0], (argv, output)
    assert "Traceback" not in output, output
    assert _listing(sandbox) == before, f"{argv} wrote files"


def _leaves(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()) -> dict[str, argparse.ArgumentParser]:
    """Every runnable command of ``parser`` (nested subcommands too), by its words."""
    subparsers = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subparsers:
        return {" ".join(path): parser}
    found: dict[str, argparse.ArgumentParser] = {}
    for action in subparsers:
        for word, sub in action.choices.items():
            found.update(_leaves(sub, (*path, word)))
    return found


def test_every_command_is_in_the_table():
    assert set(_leaves(build_parser())) == set(COMMANDS)


def test_every_option_of_every_command_is_covered():
    covered = {(command, option) for command, option, _ in BAD}
    for command, sub in _leaves(build_parser()).items():
        for action in sub._actions:
            names = action.option_strings or [action.dest]
            if any(name in FLAGS for name in names):
                continue
            assert any((command, name) in covered for name in names), f"{command} {names} has no bad values"
    commands = {command for command, _ in covered}
    assert commands <= set(COMMANDS), commands - set(COMMANDS)


def test_every_path_option_is_checked_before_work():
    """A path option typed plain ``Path`` would escape the checks of :mod:`pasmap.cli`."""
    for command, sub in _leaves(build_parser()).items():
        for action in sub._actions:
            assert action.type is not Path, f"{command} {action.option_strings}: plain Path"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_has_no_progress_and_help(sandbox, capsys, command):
    prefix, required = COMMANDS[command]
    parser = build_parser()
    args = parser.parse_args([*prefix, *[_fill(v, sandbox) for v in required], "--no-progress"])
    assert callable(args._run)
    with pytest.raises(SystemExit) as stop:
        main([*prefix, "--help"])
    assert stop.value.code == 0
    assert "--no-progress" in capsys.readouterr().out


def test_version_matches_the_package_metadata(capsys):
    expected = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert __version__ == expected
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"pasmap {expected}"


def test_python_dash_m_pasmap():
    result = subprocess.run(
        [sys.executable, "-m", "pasmap", "--version"],
        capture_output=True,
        text=True,
        check=False,
        cwd=REPO,
        env={"PYTHONPATH": str(REPO / "src"), "PATH": ""},
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"pasmap {__version__}"


def test_commands_say_where_they_wrote(sandbox, capsys, monkeypatch):
    """One line, ``pasmap: results written to ABS (entries)``, naming what this run wrote, not what was there."""
    from pasmap.experiments import dut, occupancy
    from pasmap.experiments.dut import report as dut_report

    def writes(out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "table.json").write_text("{}")
        (out / "figures").mkdir(exist_ok=True)

    (sandbox / "here").mkdir()
    (sandbox / "here" / "notes.txt").write_text("the user's, from last year")
    os.utime(sandbox / "here" / "notes.txt", (1e9, 1e9))
    monkeypatch.setattr(occupancy, "run", lambda config, out, progress=True: writes(Path(out)) or {})
    monkeypatch.setattr(occupancy, "table1_markdown", lambda table: "TABLE")
    assert main(["reproduce", "occupancy", "--quick", "--out", "there", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert captured.err == f"pasmap: results written to {sandbox / 'there'} (figures/, table.json)\n"
    assert captured.out == "TABLE\n"
    monkeypatch.setattr(
        dut, "run", lambda config, data, out, progress=True, **engine: writes(Path(out)) or {"_run_time_s": 1.0}
    )
    monkeypatch.setattr(dut_report, "dut_markdown", lambda table: "TABLE")
    assert main(["reproduce", "dut", "--dut", "data.zip", "--out", "here", "--no-progress"]) == 0
    assert capsys.readouterr().err == f"pasmap: results written to {sandbox / 'here'} (figures/, table.json)\n"


def test_error_found_late_is_one_line_and_leaves_nothing(sandbox, capsys, monkeypatch):
    from pasmap.errors import PasmapError
    from pasmap.experiments import occupancy

    def fails_after_creating_out(config, out_dir, progress=True):
        Path(out_dir).mkdir(parents=True)
        raise PasmapError("something found late")

    monkeypatch.setattr(occupancy, "run", fails_after_creating_out)
    code, output = _run(["reproduce", "occupancy", "--quick", "--out", "new/deeper", "--no-progress"], capsys)
    assert code == 2
    assert output.strip() == "pasmap: error: something found late"
    assert not (sandbox / "new").exists()


def test_existing_out_folder_and_its_files_are_kept_on_error(sandbox, capsys, monkeypatch):
    from pasmap.errors import PasmapError
    from pasmap.experiments import occupancy

    (sandbox / "mine").mkdir()
    (sandbox / "mine" / "notes.txt").write_text("keep")
    monkeypatch.setattr(occupancy, "run", lambda *a, **k: (_ for _ in ()).throw(PasmapError("late")))
    code, _ = _run(["reproduce", "occupancy", "--quick", "--out", "mine", "--no-progress"], capsys)
    assert code == 2
    assert (sandbox / "mine" / "notes.txt").read_text() == "keep"


def test_scheduler_gone_after_the_check_is_one_line(sandbox, capsys, monkeypatch):
    """A scheduler that stops answering between the check and the sweep: exit 2, one line, no traceback."""
    import dask
    import distributed  # noqa: F401  (its config defaults, before dask.config.set changes one)

    from pasmap.experiments import engine, sensor_models

    address = f"tcp://127.0.0.1:{_closed_port()}"
    monkeypatch.setattr(sensor_models, "check_scheduler", lambda scheduler: None)
    monkeypatch.setattr(
        sensor_models,
        "run",
        lambda config, out, progress=True: engine.run_tasks(abs, [1], None, scheduler=config.scheduler, progress=False),
    )
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code, output = _run(["reproduce", "sensor-models", "--quick", "--scheduler", address, "--no-progress"], capsys)
    assert code == 2, output
    assert output.strip().startswith(f"pasmap: error: --scheduler {address}: ") and "\n" not in output.strip()


# --- drawn values -----------------------------------------------------------------------------

#: (command, option, smallest valid, largest valid or None) of every integer option.
INT_RANGES = [
    ("reproduce occupancy", "--trials", 11, MAX_TRIALS),
    ("reproduce occupancy", "--seed", 0, MAX_SEED),
    ("reproduce occupancy", "--k", 1, None),
    ("reproduce occupancy", "--workers", 1, os.cpu_count() or 1),
    ("reproduce landmarks", "--seed", 0, MAX_SEED),
    ("reproduce landmarks", "--n-splits", 1, None),
    ("reproduce dut", "--seed", 0, MAX_SEED),
    ("reproduce dut", "--bootstrap", 10, 100_000),
    ("reproduce dut", "--workers", 1, os.cpu_count() or 1),
    ("reproduce online", "--trials", 11, MAX_TRIALS),
    ("reproduce online", "--seed", 0, MAX_SEED),
    ("reproduce online", "--k", 1, None),
    ("reproduce online", "--lead-cars", 0, 5),
    ("reproduce online", "--left-lane-cars", 0, 5),
    ("reproduce sensor-models", "--trials", 11, MAX_TRIALS),
    ("reproduce sensor-models", "--seed", 0, MAX_SEED),
    ("reproduce sensor-models", "--workers", 1, os.cpu_count() or 1),
    ("fit occupancy", "--trials", 11, MAX_TRIALS),
    ("fit occupancy", "--seed", 0, MAX_SEED),
    ("fit occupancy", "--k", 1, None),
    ("replay", "--seed", 0, MAX_SEED),
    ("replay", "--trial", 0, 19),  # the saved model's study has 20 trials
    ("replay", "--trials", 1, MAX_TRIALS),
    ("replay", "--lead-cars", 0, 5),
    ("replay", "--left-lane-cars", 0, 5),
    ("replay", "--vehicle", 0, None),
]


@st.composite
def _out_of_range(draw):
    command, option, low, high = draw(st.sampled_from(INT_RANGES))
    below = st.integers(max_value=low - 1)
    value = draw(st.one_of(below, st.integers(min_value=high + 1)) if high is not None else below)
    return command, option, str(value)


def _not_an_int(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return not text.startswith("-")  # "-x" would read as another option
    return False


_NOT_INT = st.text(max_size=8).filter(_not_an_int)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=_out_of_range())
def test_drawn_out_of_range_integers_are_refused(sandbox, capsys, case):
    command, option, value = case
    argv = _argv(command, option, value, sandbox)
    code, output = _run(argv, capsys)
    assert code == 2 and option in output and "Traceback" not in output, (argv, output)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=st.sampled_from([(c, o) for c, o, _, _ in INT_RANGES]), text=_NOT_INT)
def test_drawn_non_integers_are_refused(sandbox, capsys, case, text):
    command, option = case
    argv = _argv(command, option, text, sandbox)
    code, output = _run(argv, capsys)
    assert code == 2 and option in output and "Traceback" not in output, (argv, output)


def test_a_progress_bar_is_closed_before_the_error_line(sandbox, capsys, monkeypatch):
    """An error raised while a bar is drawn starts its own line (it is not glued onto the bar)."""
    from tqdm import tqdm

    from pasmap.errors import PasmapError
    from pasmap.experiments import occupancy

    def fails_during_a_bar(config, out_dir, progress=True):
        bar = tqdm(total=10, desc="mapping", file=sys.stderr)
        bar.update(3)
        raise PasmapError("something found late")

    monkeypatch.setattr(occupancy, "run", fails_during_a_bar)
    code, output = _run(["reproduce", "occupancy", "--quick", "--out", "new"], capsys)
    assert code == 2
    assert "mapping:  30%" in output and output.endswith("]\npasmap: error: something found late\n"), output
