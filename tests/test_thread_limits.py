"""``pasmap.threads.thread_limits``: threadpoolctl's limits, with the thread pools found once
while no module has been imported since."""

from __future__ import annotations

import sys
import types

from threadpoolctl import ThreadpoolController, threadpool_info

from pasmap import threads


def _openmp_threads() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "openmp"]


def test_the_limit_holds_inside_and_is_undone_after():
    import sklearn.cluster  # noqa: F401  (loads scikit-learn's OpenMP runtime)

    before = _openmp_threads()
    assert before, "no OpenMP thread pool found: the check below would hold for none"
    with threads.thread_limits(1, "openmp"):
        assert all(n == 1 for n in _openmp_threads())
        with threads.one_openmp_thread():  # nested, as an engine task that fits k-means
            assert all(n == 1 for n in _openmp_threads())
    assert _openmp_threads() == before


def test_the_pools_are_found_again_only_after_an_import(monkeypatch):
    made = []

    class Counting(ThreadpoolController):
        def __init__(self):
            made.append(1)
            super().__init__()

    monkeypatch.setattr(threads, "ThreadpoolController", Counting)
    monkeypatch.setitem(threads._FOUND, "modules", None)
    for _ in range(3):
        with threads.thread_limits(1):
            pass
    assert len(made) == 1
    monkeypatch.setitem(sys.modules, "pasmap_test_new_module", types.ModuleType("pasmap_test_new_module"))
    with threads.thread_limits(1):
        pass
    assert len(made) == 2
