"""``benchmarks/bench_pipeline.py``: the profile's attribution to laps and work stages.

A deterministic clock (one tick per profiler event) makes the profiled "time" a count of calls,
so the expected seconds are known without timing anything.
"""

from __future__ import annotations

import importlib.util
import itertools
import sys
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_pipeline.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_pipeline", _PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_pipeline"] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("bench_pipeline", None)


def _tick():
    pass


def spin(n):
    for _ in range(n):
        _tick()


def engine(func, n):
    """Every task goes through the same frame, as the task engine's do."""
    return func(n)


def draw(depth):
    """A drawing that draws its children through one of two frames (as artists do)."""
    if depth:
        (child_a if depth % 2 else child_b)(depth - 1)
    spin(5)


def child_a(depth):
    draw(depth)


def child_b(depth):
    draw(depth)


def figure():
    draw(30)  # draw -> child_a -> draw -> child_b -> ...: each level's time is inside the one above


def _ticks():
    counter = itertools.count()
    return lambda: float(next(counter))


def test_work_reached_through_one_engine_frame_goes_to_the_lap_that_ran_it(bench, monkeypatch):
    monkeypatch.setitem(bench.STAGES, "work", {"spinning": ["test_bench_pipeline:spin"]})
    monkeypatch.setitem(bench.STAGES, "steps", {})
    profiles = bench.LapProfiles(_ticks())
    profiles.start()
    engine(spin, 1000)
    profiles.lap("big")
    engine(spin, 10)
    profiles.lap("small")
    profiles.finish()
    result = bench.attribute(profiles.stats)
    by_lap = result["work"]["spinning"]["by_phase"]
    assert by_lap["big"] > 50 * by_lap["small"] > 0
    assert result["total_s"] == pytest.approx(sum(result["phases"].values()))
    assert set(result["phases"]) == {"big", "small", bench.AFTER_LAPS}


def test_nested_calls_of_a_work_stage_count_once(bench, monkeypatch):
    monkeypatch.setitem(bench.STAGES, "work", {"drawing": ["test_bench_pipeline:draw"]})
    monkeypatch.setitem(bench.STAGES, "steps", {})
    profiles = bench.LapProfiles(_ticks())
    profiles.start()
    figure()
    profiles.lap("figures")
    draw(30)  # from the test's own frame, which the profiler never saw start
    profiles.lap("unseen caller")
    profiles.finish()
    result = bench.attribute(profiles.stats)
    for lap in ("figures", "unseen caller"):
        drawn = result["work"]["drawing"]["by_phase"][lap]
        assert 0.9 * result["phases"][lap] <= drawn <= result["phases"][lap], lap
