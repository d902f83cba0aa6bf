"""Start-up time of the ``pasmap`` command against a bare Python start, measured in one run.

Usage::

    python benchmarks/bench_cli_startup.py [--repeat 20]

Times, as wall clock of a fresh process (``subprocess.run``), rounds interleaved so that a busy
machine slows every candidate alike:

- ``python -c pass``: the interpreter's own start, the baseline;
- ``pasmap --help``: the top-level help;
- ``pasmap reproduce occupancy --help``: a command's help (its options are declared without the
  experiment module);
- ``pasmap reproduce occupancy --seed -1``: a one-line argument error (exit status 2).

``pasmap`` is the console script beside this Python (``python -m pasmap`` where there is none).
Printed per candidate: the median and the best time [s] and the median's ratio to the baseline's
median; the target is under 0.3 s for the help and the error.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

TARGET_S = 0.3


def pasmap_command() -> list[str]:
    """The installed console script beside this interpreter, else ``python -m pasmap``."""
    script = Path(sys.executable).with_name("pasmap")
    if script.is_file():
        return [str(script)]
    found = shutil.which("pasmap")
    return [found] if found else [sys.executable, "-m", "pasmap"]


def wall_s(argv: list[str], expect: int) -> float:
    start = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    elapsed = time.perf_counter() - start
    if done.returncode != expect:
        raise SystemExit(
            f"{' '.join(argv)}: exit status {done.returncode}, expected {expect}: "
            f"{done.stderr.decode(errors='replace').strip()}"
        )
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="rounds (default 20)")
    args = parser.parse_args()
    pasmap = pasmap_command()
    candidates = {
        "python -c pass": ([sys.executable, "-c", "pass"], 0),
        "pasmap --help": ([*pasmap, "--help"], 0),
        "pasmap reproduce occupancy --help": ([*pasmap, "reproduce", "occupancy", "--help"], 0),
        "pasmap reproduce occupancy --seed -1": ([*pasmap, "reproduce", "occupancy", "--seed", "-1"], 2),
    }
    for argv, expect in candidates.values():  # warm the file cache and the bytecode
        wall_s(argv, expect)
    times: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(args.repeat):
        for name, (argv, expect) in candidates.items():
            times[name].append(wall_s(argv, expect))
    base = statistics.median(times["python -c pass"])
    print(f"pasmap = {' '.join(pasmap)}; {args.repeat} rounds, interleaved")
    print(f"{'command':40s} {'median s':>9s} {'best s':>8s} {'ratio':>6s}")
    for name, values in times.items():
        median = statistics.median(values)
        mark = "" if name == "python -c pass" else ("  under 0.3 s" if median < TARGET_S else "  OVER 0.3 s")
        print(f"{name:40s} {median:9.3f} {min(values):8.3f} {median / base:6.1f}{mark}")


if __name__ == "__main__":
    main()
