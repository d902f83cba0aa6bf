"""Ctrl-C, as a terminal sends it (SIGINT to the whole process group), into real runs.

Each run is a fresh ``python -m pasmap`` in its own session, interrupted while its worker
processes (a process pool, a local Dask cluster) are busy, or earlier; then: exit status 130, the
one line ``pasmap: interrupted`` on stderr and nothing else, no process of the session left, no
output folder the run created, and a user's folder as it was.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _start(argv: list[str], cwd: Path, tmpdir: Path | None = None) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "MPLBACKEND": "Agg"}
    if tmpdir is not None:
        env["TMPDIR"] = str(tmpdir)
    return subprocess.Popen(
        [sys.executable, "-m", "pasmap", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env=env,
        start_new_session=True,
    )


def _workers(pid: int) -> list[psutil.Process]:
    """Descendants that do work (not the multiprocessing resource tracker)."""
    try:
        children = psutil.Process(pid).children(recursive=True)
    except psutil.Error:
        return []
    found = []
    for child in children:
        try:
            if "resource_tracker" not in " ".join(child.cmdline()):
                found.append(child)
        except psutil.Error:
            pass
    return found


def _wait_for_workers(process: subprocess.Popen[str], count: int, timeout_s: float = 240.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(_workers(process.pid)) < count:
        if process.poll() is not None:
            pytest.fail(f"the run ended before its workers started: {process.communicate()[1][-2000:]}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"no {count} worker processes within {timeout_s:.0f} s")
        time.sleep(0.2)


def _session_processes(session: int) -> list[str]:
    """Processes of the session still alive (a zombie has exited; it waits only to be reaped)."""
    alive = []
    for process in psutil.process_iter(["pid", "status", "cmdline"]):
        try:
            if os.getsid(process.pid) == session and process.info["status"] != psutil.STATUS_ZOMBIE:
                alive.append(f"{process.pid} {' '.join(process.info['cmdline'] or [])}")
        except (OSError, psutil.Error):
            pass
    return alive


def _interrupt(process: subprocess.Popen[str]) -> tuple[int, str, str]:
    """Ctrl-C as a terminal sends it: SIGINT to every process of the group."""
    os.killpg(process.pid, signal.SIGINT)
    try:
        out, err = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
        pytest.fail(f"still running 60 s after Ctrl-C: {err[-3000:]}")
    deadline = time.monotonic() + 5.0
    while _session_processes(process.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _session_processes(process.pid)
    assert not left, f"processes left after Ctrl-C: {left}"
    return process.returncode, out, err


def test_ctrl_c_while_the_process_pool_maps(tmp_path: Path) -> None:
    out = tmp_path / "new" / "occupancy"
    process = _start(
        ["reproduce", "occupancy", "--quick", "--workers", "2", "--no-progress", "--out", str(out)], tmp_path
    )
    _wait_for_workers(process, 2)
    time.sleep(2.0)
    code, stdout, stderr = _interrupt(process)
    assert (code, stderr) == (130, "pasmap: interrupted\n"), stderr[-3000:]
    assert stdout == ""
    assert not (tmp_path / "new").exists()


def _interrupt_once_under_tmpdir(tmp_path: Path, pattern: str) -> tuple[list[str], Path]:
    """Run ``reproduce occupancy --quick`` with ``TMPDIR`` in a test folder, Ctrl-C it as soon as
    ``pattern`` matches there; check exit 130, the one line and no output. Returns the kinds of
    ``pasmap-*`` folders held at the interrupt and the ``TMPDIR`` folder."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    out = tmp_path / "occupancy"
    process = _start(
        ["reproduce", "occupancy", "--quick", "--workers", "2", "--no-progress", "--out", str(out)], tmp_path, scratch
    )
    deadline = time.monotonic() + 240.0
    while not any(scratch.glob(pattern)):
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            pytest.fail(
                f"nothing matched {pattern} under TMPDIR while the run went on: {process.communicate()[1][-2000:]}"
            )
        time.sleep(0.05)
    held = sorted({p.name.split("-")[1] for p in scratch.iterdir() if p.name.startswith("pasmap-")})
    code, stdout, stderr = _interrupt(process)
    assert (code, stderr, stdout) == (130, "pasmap: interrupted\n", ""), stderr[-3000:]
    assert not out.exists()
    return held, scratch


def test_ctrl_c_while_the_training_maps_are_in_files_removes_them(tmp_path: Path) -> None:
    """The run keeps its training maps in folders under ``TMPDIR`` (``pasmap.row_file``); an
    interrupt, which ends the process without its finalizers, removes them too."""
    held, scratch = _interrupt_once_under_tmpdir(tmp_path, "pasmap-rows-*/*.u8")
    assert "rows" in held, held
    assert sorted(p.name for p in scratch.iterdir() if p.name.startswith("pasmap-")) == []


def test_ctrl_c_while_test_trials_are_kept_in_files_removes_every_scratch_folder(tmp_path: Path) -> None:
    """Later in the run, the test trials' records (``pasmap-trials-*``) and the object a pool's
    tasks share (``pasmap-engine-*``) are in folders under ``TMPDIR`` too (``pasmap.scratch``):
    none is left."""
    held, scratch = _interrupt_once_under_tmpdir(tmp_path, "pasmap-trials-*/*")
    assert "trials" in held, held
    assert sorted(p.name for p in scratch.iterdir() if p.name.startswith("pasmap-")) == []


def test_ctrl_c_while_dask_workers_run(tmp_path: Path) -> None:
    out = tmp_path / "sensor_models"
    process = _start(
        ["reproduce", "sensor-models", "--quick", "--workers", "2", "--no-progress", "--out", str(out)], tmp_path
    )
    _wait_for_workers(process, 2)
    time.sleep(2.0)
    code, stdout, stderr = _interrupt(process)
    assert (code, stderr) == (130, "pasmap: interrupted\n"), stderr[-3000:]
    assert stdout == ""
    assert not out.exists()


def test_ctrl_c_early_with_progress_bars_keeps_the_users_folder(tmp_path: Path) -> None:
    """Before any worker starts, bars on: the bar is cleared, the last line is the message, and the
    user's folder keeps exactly what it had."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    process = _start(["reproduce", "occupancy", "--quick", "--workers", "2", "--out", str(out)], tmp_path)
    time.sleep(3.0)
    code, _, stderr = _interrupt(process)
    assert code == 130
    assert "Traceback" not in stderr and stderr.count("pasmap:") == 1
    assert stderr.endswith("pasmap: interrupted\n")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"] and (out / "notes.txt").read_text() == "keep"


def test_a_stopped_and_continued_run_goes_on(tmp_path: Path) -> None:
    """Ctrl-Z then ``fg`` (SIGSTOP, SIGCONT), as a shell's job control or a debugger's or a
    sampling profiler's stop does: the wait for SIGINT may then return a record with no signal in
    it, which is no interrupt. The run finishes and writes its results."""
    out = tmp_path / "occupancy"
    process = _start(
        ["reproduce", "occupancy", "--quick", "--workers", "2", "--no-progress", "--out", str(out)], tmp_path
    )
    _wait_for_workers(process, 2)
    for _ in range(5):
        os.kill(process.pid, signal.SIGSTOP)
        time.sleep(0.2)
        os.kill(process.pid, signal.SIGCONT)
        time.sleep(0.3)
    try:
        _, stderr = process.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        pytest.fail("the continued run did not finish within 240 s")
    assert process.returncode == 0, stderr[-3000:]
    assert "interrupted" not in stderr
    assert (out / "table1.json").exists()
