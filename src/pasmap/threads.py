"""Thread settings that keep results the same, to the last bit, on every machine."""

from __future__ import annotations

from threadpoolctl import threadpool_limits

__all__ = ["one_openmp_thread"]


def one_openmp_thread() -> threadpool_limits:
    """A context in which OpenMP (scikit-learn's k-means, and the k-means that starts a Gaussian
    mixture) runs on one thread.

    scikit-learn's Lloyd iterations add the threads' partial sums of the centres in the order the
    threads finish, so with three or more threads the centres' last bits vary from run to run,
    and with the thread count from machine to machine. On one thread they are the same
    everywhere; on the small feature sets of actionlets one thread is also the faster (the
    parallel regions cost more than they save).
    """
    return threadpool_limits(limits=1, user_api="openmp")
