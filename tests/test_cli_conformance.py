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
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pasmap import __version__
from pasmap.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]

#: Command -> the argv that selects it, and the options it needs to get as far as validation.
COMMANDS: dict[str, tuple[list[str], list[str]]] = {
    "occupancy": (["reproduce", "occupancy"], []),
    "landmarks": (["reproduce", "landmarks"], ["--jaad", "{data}"]),
    "dut": (["reproduce", "dut"], ["--dut", "{data}"]),
    "fetch": (["data", "fetch", "jaad"], []),
}

#: Options whose bad values are not a value (flags) or cannot be bad (help).
FLAGS = {"--help", "--quick", "--no-progress", "--quiet", "--no-cache"}

#: Placeholders: {file} an existing file, {missing} a path that does not exist, {under_file} a
#: path below a file, {unwritable} a folder that cannot be created.
OUTPUT_BAD = ["{file}", "{under_file}", "{unwritable}"]
SEED_BAD = ["-1", "4294967296", "abc", "1.5"]

#: (command, option, bad values); values may need other options (given as a list).
BAD: list[tuple[str, str, list[str | list[str]]]] = [
    ("occupancy", "--trials", ["-5", "0", "5", "10", "14401", "1000000000", "abc", "1.5", ""]),
    ("occupancy", "--seed", SEED_BAD),
    ("occupancy", "--k", ["0", "-3", "x", ["--quick", "--k", "100000"], ["--trials", "11", "--k", "2000"]]),
    ("occupancy", "--workers", ["0", "-1", "100000", "two"]),
    ("occupancy", "--out", OUTPUT_BAD),
    ("landmarks", "--jaad", ["{missing}"]),
    ("landmarks", "--test-jaad", ["{missing}"]),
    ("landmarks", "--seed", SEED_BAD),
    ("landmarks", "--n-splits", ["0", "-2", "many"]),  # no upper bound: the landmarks module allows any count
    ("landmarks", "--train-fraction", ["0", "1", "-0.5", "1.5", "nan", "inf", "x"]),
    ("landmarks", "--out", OUTPUT_BAD),
    ("landmarks", "--cache-dir", OUTPUT_BAD),
    ("landmarks", "--selection", ["best", ""]),
    ("landmarks", "--samples", ["all", ""]),
    ("dut", "--dut", ["{missing}"]),
    ("dut", "--seed", SEED_BAD),
    ("dut", "--clips", [["--clips", "intersection_01,intersection_01"]]),
    ("dut", "--bootstrap", ["0", "-10", "9", "1000000000", "lots"]),
    ("dut", "--placements", ["nowhere", ",", "behind_10m,behind_10m"]),
    ("dut", "--best-candidates", ["svm", ",", "kmeans,kmeans", ""]),
    ("dut", "--out", OUTPUT_BAD),
    ("fetch", "dataset", [["data", "fetch", "pets"]]),
    ("fetch", "--timeout", ["0", "-1", "nan", "inf", "soon"]),
    ("fetch", "--dest", OUTPUT_BAD),
]


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """A working folder with a data file and a file; the experiments' work fails the test."""
    from pasmap.datasets import fetch
    from pasmap.experiments import dut, occupancy
    from pasmap.experiments.landmarks import runner as landmarks

    def work_started(*_args, **_kwargs):
        raise AssertionError("validation did not stop the command before work started")

    monkeypatch.setattr(occupancy, "run", work_started)
    monkeypatch.setattr(occupancy, "simulate_study", work_started)
    monkeypatch.setattr(landmarks, "load_jaad", work_started)
    monkeypatch.setattr(landmarks, "run_landmarks", work_started)
    monkeypatch.setattr(dut, "run", work_started)
    monkeypatch.setattr(fetch, "fetch_jaad", work_started)
    (tmp_path / "data.zip").write_bytes(b"not read before validation")
    (tmp_path / "a_file").write_text("x")
    monkeypatch.chdir(tmp_path)  # default --out folders would land here
    return tmp_path


def _fill(text: str, root: Path) -> str:
    """Replace a placeholder; any other text (drawn values too) is passed as it is."""
    places = {"{data}": root / "data.zip", "{file}": root / "a_file", "{missing}": root / "missing.zip",
              "{under_file}": root / "a_file" / "out", "{unwritable}": "/sys/pasmap-out"}
    return str(places.get(text, text))


def _argv(command: str, option: str, value: str | list[str], root: Path) -> list[str]:
    prefix, required = COMMANDS[command]
    if isinstance(value, list):
        if value[0] in ("reproduce", "data"):
            return [_fill(v, root) for v in value]
        extra = value
    else:
        extra = [option, value]
    if option in required:
        required = []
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
    assert option in output, (argv, output)
    assert "Traceback" not in output, output
    assert _listing(sandbox) == before, f"{argv} wrote files"


def test_every_option_of_every_command_is_covered():
    parser = build_parser()
    covered = {(command, option) for command, option, _ in BAD}
    for command, (prefix, _) in COMMANDS.items():
        sub = _subparser(parser, prefix)
        for action in sub._actions:
            names = action.option_strings or [action.dest]
            if any(name in FLAGS for name in names):
                continue
            assert any((command, name) in covered for name in names), f"{command} {names} has no bad values"


def _subparser(parser: argparse.ArgumentParser, prefix: list[str]) -> argparse.ArgumentParser:
    for word in prefix:
        subparsers = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subparsers:  # the rest of the prefix is a positional value ("jaad")
            break
        parser = subparsers[0].choices[word]
    return parser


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
    result = subprocess.run([sys.executable, "-m", "pasmap", "--version"], capture_output=True, text=True,
                            check=False, cwd=REPO, env={"PYTHONPATH": str(REPO / "src"), "PATH": ""})
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"pasmap {__version__}"


def test_commands_say_where_they_wrote(sandbox, capsys, monkeypatch):
    from pasmap.experiments import dut, occupancy

    monkeypatch.setattr(occupancy, "run", lambda *a, **k: {})
    monkeypatch.setattr(occupancy, "table1_markdown", lambda table: "TABLE")
    assert main(["reproduce", "occupancy", "--quick", "--out", "there", "--no-progress"]) == 0
    assert f"results written to {sandbox / 'there'}/" in capsys.readouterr().err
    monkeypatch.setattr(dut, "run", lambda *a, **k: {"_run_time_s": 1.0})
    monkeypatch.setattr(dut, "dut_markdown", lambda table: "TABLE")
    assert main(["reproduce", "dut", "--dut", "data.zip", "--out", "here", "--no-progress"]) == 0
    assert f"results written to {sandbox / 'here'}/" in capsys.readouterr().err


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


# --- drawn values -----------------------------------------------------------------------------

#: (command, option, smallest valid, largest valid or None) of every integer option.
INT_RANGES = [
    ("occupancy", "--trials", 11, 14_400),
    ("occupancy", "--seed", 0, 2**32 - 1),
    ("occupancy", "--k", 1, None),
    ("occupancy", "--workers", 1, os.cpu_count() or 1),
    ("landmarks", "--seed", 0, 2**32 - 1),
    ("landmarks", "--n-splits", 1, None),
    ("dut", "--seed", 0, 2**32 - 1),
    ("dut", "--bootstrap", 10, 100_000),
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
