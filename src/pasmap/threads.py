"""Thread settings that keep results the same, to the last bit, on every machine."""

from __future__ import annotations

import sys
from typing import Any

from threadpoolctl import ThreadpoolController

__all__ = ["one_openmp_thread", "thread_limits"]

# The thread pools found last, and how many modules were imported then.
_FOUND: dict[str, Any] = {"modules": None, "controller": None}


def thread_limits(limits: int, user_api: str | None = None) -> Any:
    """``threadpoolctl.threadpool_limits(limits=limits, user_api=user_api)``, the same context,
    without looking for the thread pools again while no module has been imported since.

    Finding them inspects every shared library the process has loaded: milliseconds a call, more
    than many of the engine's tasks take. Native libraries come in with the modules that import
    them, so the pools found are kept until the number of imported modules changes.
    """
    if _FOUND["modules"] != len(sys.modules):
        _FOUND["controller"] = ThreadpoolController()
        _FOUND["modules"] = len(sys.modules)  # after: finding the pools may import modules itself
    return _FOUND["controller"].limit(limits=limits, user_api=user_api)


def one_openmp_thread() -> Any:
    """A context in which OpenMP (scikit-learn's k-means, and the k-means that starts a Gaussian
    mixture) runs on one thread.

    scikit-learn's Lloyd iterations add the threads' partial sums of the centres in the order the
    threads finish, so with three or more threads the centres' last bits vary from run to run,
    and with the thread count from machine to machine. On one thread they are the same
    everywhere; on the small feature sets of actionlets one thread is also the faster (the
    parallel regions cost more than they save).
    """
    return thread_limits(1, "openmp")
