"""Where the time of ``pasmap reproduce occupancy`` goes, stage by stage.

    python benchmarks/bench_pipeline.py [--trials N] [--seed S] [--workers 1] [--save out.json]
    python benchmarks/bench_pipeline.py ... --compare before.json     # run, then before vs now
    python benchmarks/bench_pipeline.py --compare before.json after.json   # two saved runs, no run

Runs the study in-process through the command line (``pasmap reproduce occupancy``) under
cProfile and prints two tables:

1. The runner's own wall-clock laps (``timings.json``), with their share of the run.
2. Profiled stages. *Phases* are the runner's laps: each lap runs under a profiler of its own,
   so whatever runs during a lap is that lap's, exactly, whichever code path reaches it (the
   engine's tasks, run in this process with ``--workers 1``, included); the phases add up to the
   run. *Work* stages say what library work it is (raycasting, k-means, posteriors...), found by
   FUNCTION NAME (``STAGES`` below; the only place to update when the code moves), with the laps
   that spend it.

cProfile adds overhead to every Python call (per-step and per-cell loops pay the most), so the
profiled seconds exceed the laps of a plain run; ``--no-profile`` runs without it (laps only).
With ``--workers 2`` the mapping and scoring of trials run in other processes that the profiler
does not see: profile with ``--workers 1``. Absolute times depend on what else runs on the
machine: the load average is printed before and after, and ``--timer cpu`` profiles with this
process's CPU time (its threads summed), which moves much less than wall time when other
processes share the cores.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: Stage -> function names (``name`` or ``module:name``; ``module`` matches a file's stem or any
#: folder of its path). Work: what it is; steps: runner steps that several laps take.
STAGES: dict[str, dict[str, list[str]]] = {
    "work": {
        "lidar raycasting (standard grid)": ["lidar:scan_cell_states", "lidar:scan_cell_states_batch"],
        "lidar: pedestrians seen": ["pipeline:pedestrians_seen_by_lidar", "pipeline:pedestrians_seen_by_lidar_batch"],
        "tracker": ["tracking:estimate_track", "tracking:measure_positions"],
        "map_episode, rest (truth rasters, features)": ["pipeline:map_episode"],
        "k-means (actionlets)": ["actionlets:fit"],
        "sensor-model counts + base rate": ["empirical:fit", "imputation:_hidden_counts"],
        "posterior (fusion)": ["imputation:posterior", "imputation:_posterior_block", "posteriors:posteriors"],
        "clamp log-loss": ["imputation:hidden_log_loss_by_clamp", "selection:hidden_log_loss_by_clamp"],
        "image similarity psi": ["metrics:image_similarity_batch"],
        "per-trial evidence records": [
            "driver_evidence:trial_evidence",
            "occupancy_scoring:evidence_of_frames",
            "scoring:evidence_of_frames",
        ],
        "matplotlib": ["matplotlib:savefig", "matplotlib:draw_wrapper"],
        "simulation (test trials again where they are scored)": ["simulate:simulate_trial"],
        "trial store (records to files and back)": [
            "trial_store:append",
            "trial_store:add_evidence",
            "trial_store:read",
        ],
    },
    "steps": {
        "k search": ["search_k", "k_search_row"],
        "grouped-CV tuning (pooling, threshold)": ["tune_by_grouped_cv"],
        "prior clamp on validation trials": ["tune_prior_clamp"],
        "refits for warning thresholds": ["occupancy:_refit"],
        "re-mapping of figure-example candidates": ["occupancy:pick_example"],
        "out-of-fold evidence of pool trials": ["occupancy:_pool_evidence"],
        "score test trials (after mapping)": ["score_frames"],
        "map_episode (all of it)": ["pipeline:map_episode"],
    },
}
#: Work stages whose time is also inside another work stage (printed indented, not double counted).
NESTED_WORK = {
    "lidar raycasting (standard grid)": "map_episode, rest (truth rasters, features)",
    "lidar: pedestrians seen": "map_episode, rest (truth rasters, features)",
    "tracker": "map_episode, rest (truth rasters, features)",
}

Key = tuple[str, int, str]


def _matches(key: Key, pattern: str) -> bool:
    filename, _, function = key
    module, _, name = pattern.rpartition(":")
    if function != name and function != name.rpartition(".")[2]:
        return False
    if not module:
        return True
    parts = Path(filename).with_suffix("").parts
    return module in parts


def _keys(stats: dict[Key, Any], patterns: list[str]) -> set[Key]:
    return {key for key in stats if any(_matches(key, p) for p in patterns)}


def _descendants(children: dict[Key, set[Key]], roots: set[Key]) -> set[Key]:
    """Every function that ``roots`` reach, directly or through others (not the roots themselves
    unless they reach themselves)."""
    seen: set[Key] = set()
    frontier = [child for key in roots for child in children.get(key, ())]
    while frontier:
        key = frontier.pop()
        if key not in seen:
            seen.add(key)
            frontier.extend(children.get(key, ()))
    return seen


def _outside_time(stats: dict[Key, Any], members: set[Key]) -> dict[Key, float]:
    """Cumulative time of each caller -> member edge whose caller runs outside the members.

    A caller that a member reaches (directly or through other functions) is inside: its edges
    into members are nested calls (a drawing that draws its children), whose time the outer
    member's edge holds already. Calls from a frame that was running when the profiler started
    have no caller; a member that no other member reaches gets that part of its time under
    :data:`_UNSEEN`.
    """
    children: dict[Key, set[Key]] = {}
    for key, entry in stats.items():
        for caller in entry[4]:
            children.setdefault(caller, set()).add(key)
    inside = _descendants(children, members)
    edges: dict[Key, float] = {}
    for key in members:
        callers = stats[key][4]
        outside = 0.0
        for caller, (_, _, _, cumulative) in callers.items():
            if caller not in members and caller not in inside:
                edges[caller] = edges.get(caller, 0.0) + cumulative
                outside += cumulative
        if key not in _descendants(children, members - {key}):
            unseen = stats[key][3] - outside  # the key's time counts each outermost call once
            if unseen > 1e-9 * max(stats[key][3], 1.0):
                edges[_UNSEEN] = edges.get(_UNSEEN, 0.0) + unseen
    return edges


#: The caller of calls made from a frame the profiler did not see start.
_UNSEEN: Key = ("", 0, "(frame running when the profiler started)")


#: The phase of what runs after the runner's last lap (the result files, the command's end).
AFTER_LAPS = "after the laps (result files)"


def attribute(stats_by_lap: dict[str, dict[Key, Any]]) -> dict[str, Any]:
    """Seconds per phase (lap) and per work stage, with its split over the laps, from the raw
    pstats of each lap's profiler."""
    phases = {lap: sum(entry[2] for entry in stats.values()) for lap, stats in stats_by_lap.items()}
    unmatched: list[str] = []
    split: dict[str, dict[str, dict[str, Any]]] = {"work": {}, "steps": {}}
    for kind, table in split.items():
        for name, patterns in STAGES[kind].items():
            by_phase: dict[str, float] = {}
            found = False
            for lap, stats in stats_by_lap.items():
                keys = _keys(stats, patterns)
                found = found or bool(keys)
                seconds = sum(_outside_time(stats, keys).values())
                if seconds:
                    by_phase[lap] = seconds
            if not found:
                unmatched.append(name)
            table[name] = {"seconds": sum(by_phase.values()), "by_phase": by_phase}
    work = split["work"]
    for inner, outer in NESTED_WORK.items():  # the outer stage keeps only its own rest
        if inner in work and outer in work:
            work[outer]["seconds"] -= work[inner]["seconds"]
            for phase, value in work[inner]["by_phase"].items():
                work[outer]["by_phase"][phase] = work[outer]["by_phase"].get(phase, 0.0) - value
    return {
        "phases": phases,
        "work": work,
        "steps": split["steps"],
        "unmatched": unmatched,
        "total_s": sum(phases.values()),
    }


class LapProfiles:
    """A profiler per lap of the occupancy runner: ``lap(name)`` closes the running one under
    ``name`` and starts the next (``finish`` closes the last one, under :data:`AFTER_LAPS`)."""

    def __init__(self, clock: Any) -> None:
        self.clock = clock
        self.stats: dict[str, dict[Key, Any]] = {}
        self._profiler: cProfile.Profile | None = None

    def start(self) -> None:
        self._profiler = cProfile.Profile(self.clock)
        self._profiler.enable()

    def _close(self, name: str) -> None:
        assert self._profiler is not None
        self._profiler.disable()
        stats = pstats.Stats(self._profiler).stats  # type: ignore[attr-defined]
        if name in self.stats:  # a lap name met twice: add up
            stats = _merged(self.stats[name], stats)
        self.stats[name] = stats
        self._profiler = None

    def lap(self, name: str) -> None:
        self._close(name)
        self.start()

    def finish(self) -> None:
        self._close(AFTER_LAPS)


def _merged(a: dict[Key, Any], b: dict[Key, Any]) -> dict[Key, Any]:
    out = dict(a)
    for key, (cc, nc, tt, ct, callers) in b.items():
        if key not in out:
            out[key] = (cc, nc, tt, ct, callers)
            continue
        cc0, nc0, tt0, ct0, callers0 = out[key]
        merged = dict(callers0)
        for caller, edge in callers.items():
            old = merged.get(caller)
            merged[caller] = edge if old is None else tuple(x + y for x, y in zip(old, edge, strict=True))
        out[key] = (cc0 + cc, nc0 + nc, tt0 + tt, ct0 + ct, merged)
    return out


@contextlib.contextmanager
def profiled_laps(clock: Any) -> Any:
    """Profile each lap of ``pasmap.experiments.occupancy.runner`` on its own while the body runs."""
    from pasmap.experiments.occupancy import runner

    profiles = LapProfiles(clock)
    original = runner._Laps.__call__

    def lap(self: Any, name: str) -> None:
        original(self, name)
        profiles.lap(name)

    runner._Laps.__call__ = lap  # type: ignore[method-assign]
    profiles.start()
    try:
        yield profiles
    finally:
        profiles.finish()
        runner._Laps.__call__ = original  # type: ignore[method-assign]


def _load() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def _commit() -> str:
    """Commit of the checkout that ``pasmap`` is imported from ("unknown" outside a git checkout)."""
    import pasmap

    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(pasmap.__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run_study(
    trials: int | None, seed: int, workers: int, quick: bool, profile: bool, timer: str = "wall"
) -> dict[str, Any]:
    """Run ``pasmap reproduce occupancy`` in this process; laps, profile attribution and wall time."""
    from pasmap.cli import main as pasmap_main

    load_before = _load()
    with tempfile.TemporaryDirectory() as out:
        argv = ["reproduce", "occupancy", "--seed", str(seed), "--workers", str(workers), "--out", out]
        argv += ["--no-progress", *(["--quick"] if quick else []), *(["--trials", str(trials)] if trials else [])]
        clock = time.process_time if timer == "cpu" else time.perf_counter
        profiles: LapProfiles | None = None
        start, cpu_start = time.perf_counter(), time.process_time()
        with contextlib.redirect_stdout(io.StringIO()):
            if profile:
                with profiled_laps(clock) as profiles:
                    code = pasmap_main(argv)
            else:
                code = pasmap_main(argv)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        if code != 0:
            raise SystemExit(f"pasmap {' '.join(argv)} failed with exit status {code}")
        laps = json.loads((Path(out) / "timings.json").read_text(encoding="utf-8"))
    result: dict[str, Any] = {
        "meta": {
            "trials": trials,
            "quick": quick,
            "seed": seed,
            "workers": workers,
            "profiled": profile,
            "timer": timer,
            "commit": _commit(),
            "pasmap": str(Path(__import__("pasmap").__file__).parent),
            "cpus": os.cpu_count(),
            "load_before": load_before,
            "load_after": _load(),
            "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        },
        "wall_s": wall,
        "cpu_s": cpu,
        "laps": laps,
    }
    if profiles is not None:
        result["profile"] = attribute(profiles.stats)
    return result


def _row(cells: list[str], widths: list[int]) -> str:
    last = len(cells) - 1 if len(cells) > 3 else len(cells)  # a fourth column is text
    return "  ".join(
        c.rjust(w) if 0 < i < last else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
    ).rstrip()


def _table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [_row(header, widths), _row(["-" * w for w in widths], widths)]
    return "\n".join(lines + [_row(r, widths) for r in rows])


def _share(seconds: float, total: float) -> str:
    return f"{100 * seconds / total:.1f}%" if total > 0 else "-"


def report(result: dict[str, Any]) -> str:
    """The two tables of one run."""
    meta = result["meta"]
    size = "--quick" if meta["quick"] else f"--trials {meta['trials'] or 1440}"
    text = [
        f"pasmap reproduce occupancy {size} --seed {meta['seed']} --workers {meta['workers']} "
        f"(commit {meta['commit']}, {meta['cpus']} CPUs, load {meta['load_before']} before, "
        f"{meta['load_after']} after; {'under cProfile' if meta['profiled'] else 'no profiler'})",
        f"wall time {result['wall_s']:.1f} s, CPU time of this process {result.get('cpu_s', float('nan')):.1f} s "
        "(its threads summed; worker processes not included)",
        "",
        "1. Runner laps (timings.json, wall clock)",
    ]
    laps = dict(result["laps"])
    total = float(laps.pop("total_s", sum(laps.values())))
    rows = [[name.removesuffix("_s"), f"{s:.1f}", _share(s, total)] for name, s in laps.items()]
    text.append(_table(["lap", "seconds", "share"], [*rows, ["total", f"{total:.1f}", "100%"]]))
    if "profile" in result:
        prof = result["profile"]
        total = prof["total_s"]
        clock = "CPU" if meta.get("timer") == "cpu" else "wall"
        text += [
            "",
            f"2a. Profiled phases (the runner's laps, each profiled on its own; cProfile {clock} seconds; the first lap includes the command's start)",
        ]
        rows = [[n, f"{s:.1f}", _share(s, total)] for n, s in prof["phases"].items()]
        text.append(_table(["phase", "seconds", "share"], [*rows, ["total", f"{total:.1f}", "100%"]]))
        for kind, title in (
            ("work", "2b. Profiled work (what; share of the run; the laps that spend most of it)"),
            ("steps", "2c. Runner steps (overlap the work above)"),
        ):
            text += ["", title]
            rows = []
            for name, entry in prof.get(kind, {}).items():
                where = sorted(entry["by_phase"].items(), key=lambda kv: -kv[1])[:3]
                label = ("  " if kind == "work" and name in NESTED_WORK else "") + name
                spent = ", ".join(f"{p} {s:.1f}" for p, s in where if s >= 0.05)
                rows.append([label, f"{entry['seconds']:.1f}", _share(entry["seconds"], total), spent])
            text.append(_table([kind, "seconds", "share", "where (seconds)"], rows))
        if prof["unmatched"]:
            text.append(f"\nWARNING: no function matched stage(s) {prof['unmatched']}: update STAGES")
        text.append(
            "\ncProfile overhead inflates Python-heavy stages (per-step and per-cell loops) more than "
            "numpy- or C-heavy ones; compare the laps of a --no-profile run for wall-clock shares."
        )
    return "\n".join(text)


def compare(before: dict[str, Any], after: dict[str, Any]) -> str:
    """Before vs after: the laps, and the profiled phases and work where both have them."""

    def block(title: str, a: dict[str, float], b: dict[str, float]) -> str:
        rows = []
        for name in list(dict.fromkeys([*a, *b])):
            x, y = a.get(name), b.get(name)
            ratio = f"{x / y:.2f}x" if x and y else "-"
            rows.append(
                [name, "-" if x is None else f"{x:.1f}", "-" if y is None else f"{y:.1f}", ratio,
                 "-" if x is None or y is None else f"{y - x:+.1f}"]
            )  # fmt: skip
        return title + "\n" + _table(["stage", "before s", "after s", "speed-up", "change s"], rows)

    text = [
        f"{label}: commit {r['meta']['commit']}, load {r['meta']['load_before']} (before the run), "
        f"wall {r['wall_s']:.1f} s, CPU {r.get('cpu_s', float('nan')):.1f} s, "
        f"{'profiled (' + r['meta'].get('timer', 'wall') + ' clock)' if r['meta']['profiled'] else 'no profiler'}"
        for label, r in (("before", before), ("after ", after))
    ]
    for key in ("trials", "quick", "seed", "workers", "timer"):
        if before["meta"].get(key) != after["meta"].get(key):
            text.append(
                f"WARNING: {key} differs ({before['meta'].get(key)} vs {after['meta'].get(key)}): not comparable"
            )
    text += ["", block("Runner laps", before["laps"], after["laps"])]
    if "profile" in before and "profile" in after:
        text += ["", block("Profiled phases", before["profile"]["phases"], after["profile"]["phases"])]
        a = {n: e["seconds"] for n, e in before["profile"]["work"].items()}
        b = {n: e["seconds"] for n, e in after["profile"]["work"].items()}
        text += ["", block("Profiled work", a, b)]
        a = {n: e["seconds"] for n, e in before["profile"].get("steps", {}).items()}
        b = {n: e["seconds"] for n, e in after["profile"].get("steps", {}).items()}
        text += ["", block("Runner steps", a, b)]
    return "\n".join(text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=None, help="trials (default: the study's 1,440)")
    parser.add_argument("--quick", action="store_true", help="the 60-trial --quick configuration")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="1 (default) lets the profiler see everything")
    parser.add_argument("--no-profile", action="store_true", help="laps only, without the profiler's overhead")
    parser.add_argument(
        "--timer",
        choices=("wall", "cpu"),
        default="wall",
        help="profiler clock: wall (default) or this process's CPU time (steadier on a shared machine)",
    )
    parser.add_argument("--save", type=Path, help="write this run's numbers as JSON")
    parser.add_argument("--compare", type=Path, nargs="+", metavar="JSON", help="BEFORE [AFTER] saved by --save")
    args = parser.parse_args()
    if args.compare and len(args.compare) > 2:
        parser.error("--compare takes one or two files")
    if args.compare and len(args.compare) == 2:
        before, after = (json.loads(p.read_text(encoding="utf-8")) for p in args.compare)
        print(compare(before, after))
        return 0
    if args.workers > 1 and not args.no_profile:
        print("note: with --workers > 1 the profiler sees only the main process", file=sys.stderr)
    result = run_study(args.trials, args.seed, args.workers, args.quick, not args.no_profile, args.timer)
    print(report(result))
    if args.save:
        args.save.write_text(json.dumps(result, indent=1), encoding="utf-8")
    if args.compare:
        print("\n" + compare(json.loads(args.compare[0].read_text(encoding="utf-8")), result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
