"""The one task engine: independent tasks on local processes or a Dask cluster, results in task order.

Every study that fans out (mapping and scoring trials, the sensor-model sweep, the DUT folds,
closed-loop driving) hands this module a list of tasks ``func(task, shared)``: ``shared`` reaches
every worker once and each task's result comes back in the order of the tasks, whatever order
they finish in, so the outcome does not depend on the engine:

* ``scheduler=None`` (the default): ``workers`` local processes (``spawn``, so no worker inherits
  threads that k-means has started), started at the first call and kept for the next ones;
  ``shared`` is written once into a memory-mapped file that every worker maps
  (:mod:`pasmap.experiments.transport`), not copied into each; with ``workers=1`` or fewer
  tasks than ``INLINE_BELOW``, the tasks run in this process;
* ``scheduler="synchronous"``: a plain loop in this process, the reference;
* ``scheduler="tcp://host:8786"`` (any address): the same tasks on a running Dask cluster
  (``distributed``), whose workers must have pasmap installed; ``shared`` is scattered once
  (``Client.scatter(..., broadcast=True)``).

:func:`iter_tasks` yields the results as they come, in task order, so that a caller can reduce
them without holding all of them (sums of histograms); :func:`run_tasks` returns the list.
:func:`check_scheduler` checks an address before any work (its form, then that something listens
there), so that a typo does not surface only after the simulation.

Every task runs with BLAS and OpenMP limited to one thread (``threadpoolctl``), so that sums are
taken in the same order on every engine and results are bit-identical to the serial run.

Local workers keep freed mid-sized blocks for reuse (:func:`pasmap.allocator.keep_freed_memory`):
their tasks compute arrays of the same sizes again and again. A worker gives them back when
the tasks of another engine call reach it (another step of the run, with other sizes). The
process that receives the results gives its freed blocks back every :data:`RELEASE_EVERY` results
(:func:`pasmap.allocator.release_freed_memory`): they arrive in blocks of many sizes that it
frees again.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import socket
import sys
import threading
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar
from urllib.parse import urlsplit

from tqdm import tqdm

from pasmap.allocator import keep_freed_memory, release_freed_memory
from pasmap.errors import PasmapError
from pasmap.experiments.transport import SharedFile, load_shared, write_shared
from pasmap.scratch import scratch_folder
from pasmap.threads import thread_limits

__all__ = [
    "INLINE_BELOW",
    "SYNCHRONOUS",
    "check_scheduler",
    "chunked",
    "iter_tasks",
    "run_tasks",
    "shutdown_local_pools",
]

#: ``scheduler`` value that runs the tasks in this process, one after the other.
SYNCHRONOUS = "synchronous"
#: Dask address schemes reached over TCP (``ucx`` is accepted but not probed).
_TCP_SCHEMES = ("tcp", "tls", "ws", "wss")

#: With fewer tasks than this, local work runs in this process (starting processes costs more).
INLINE_BELOW = 4

T = TypeVar("T")
R = TypeVar("R")


def _single_threaded(func: Callable[[T, Any], R], task: T, shared: Any, threads: int | None = 1) -> R:
    if threads is None:  # the libraries' own thread pools, as in the main process
        return func(task, shared)
    with thread_limits(threads):
        return func(task, shared)


# The shared object a local worker last loaded, and the file it came from (module level:
# workers import it). One engine call's tasks all name the same file, so a worker loads it once.
_WORKER_SHARED: dict[str, Any] = {"path": None, "shared": None, "set_up": False}


def _progress_bars_lock_threads_only() -> None:
    """Give tqdm a thread lock in a worker process: its default lock is a multiprocessing one, a
    named semaphore that a worker terminated by Ctrl-C leaves for the resource tracker to report
    (a worker's bars, all disabled, are drawn by no other process)."""
    import tqdm

    tqdm.tqdm.set_lock(threading.RLock())


def _in_worker(call: tuple[Callable[[T, Any], R], T, int | None, SharedFile]) -> R:
    func, task, threads, ref = call
    if not _WORKER_SHARED["set_up"]:
        # At the first task rather than as the pool's initializer: with an initializer, Ctrl-C
        # during the pool's work at times left a semaphore for the resource tracker to report.
        keep_freed_memory()
        _progress_bars_lock_threads_only()
        _WORKER_SHARED["set_up"] = True
    if _WORKER_SHARED["path"] != ref.path:
        _WORKER_SHARED["shared"] = None  # let the previous call's object go first
        # A new engine call: the blocks kept for the previous call's tasks, of sizes its tasks
        # computed, leave the heap (the steps of a run do not share their sizes).
        release_freed_memory()
        _WORKER_SHARED["shared"] = load_shared(ref)
        _WORKER_SHARED["path"] = ref.path
    return _single_threaded(func, task, _WORKER_SHARED["shared"], threads)


#: Results handed over between two releases of the heap's free memory (a release takes milliseconds).
RELEASE_EVERY = 16


# Local worker processes, started once and kept for the life of this process: starting a
# process and importing pasmap there costs seconds, every engine call would pay it. They are
# keyed by their number and by the thread settings of the environment they inherit (which set
# the libraries' default thread pools, those of a task run with ``threads=None``).
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")
_LOCAL_POOLS: dict[tuple[Any, ...], ProcessPoolExecutor] = {}


def _pool_key(workers: int) -> tuple[Any, ...]:
    return (workers, *(os.environ.get(name) for name in _THREAD_VARIABLES))


def _local_pool(workers: int) -> ProcessPoolExecutor:
    key = _pool_key(workers)
    pool = _LOCAL_POOLS.get(key)
    if pool is None:
        shutdown_local_pools()  # one set of workers at a time
        pool = _LOCAL_POOLS[key] = ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn")
        )
    return pool


def shutdown_local_pools() -> None:
    """Stop the local worker processes (they are started again when next needed)."""
    while _LOCAL_POOLS:
        _, pool = _LOCAL_POOLS.popitem()
        pool.shutdown(wait=True, cancel_futures=True)


atexit.register(shutdown_local_pools)


def _local_tasks(
    func: Callable[[T, Any], R], tasks: Sequence[T], shared: Any, workers: int, threads: int | None
) -> Iterator[R]:
    """The tasks on the local worker processes, in task order; ``shared`` goes by file.

    A result is let go as soon as it is handed over: the futures still pending are the only
    ones kept, so that a caller that reduces the results as they come (summed histograms, a
    stacked pool) holds no more than it keeps itself. Every :data:`RELEASE_EVERY` results the
    heap's free memory is given back (:func:`pasmap.allocator.release_freed_memory`): the
    results arrive unpickled into blocks of many sizes that the caller frees again.
    """
    with scratch_folder("pasmap-engine-") as directory:
        ref = write_shared(shared, directory)
        pool = _local_pool(workers)
        pending: deque[Future[R]] = deque()
        try:
            pending.extend(pool.submit(_in_worker, (func, task, threads, ref)) for task in tasks)
            handed = 0
            while pending:
                result = pending.popleft().result()
                yield result
                del result
                handed += 1
                if handed % RELEASE_EVERY == 0:
                    release_freed_memory()  # the results' blocks, let go by the caller, leave the heap
        except BrokenProcessPool:
            _LOCAL_POOLS.pop(_pool_key(workers), None)  # a worker died: the next call starts new ones
            raise
        finally:
            for future in pending:
                future.cancel()
            wait(pending)  # nothing may read the file once it is removed


def chunked(items: Sequence[T], size: int) -> list[list[T]]:
    """``items`` cut into consecutive lists of ``size`` (the last may be shorter): one task each."""
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


def check_scheduler(scheduler: str | None, timeout_s: float = 5.0) -> None:
    """Check a ``scheduler`` value before any work: None, ``"synchronous"`` or a reachable address.

    An address is ``[scheme://]host:port`` (scheme ``tcp`` by default; ``tls``, ``ws``, ``wss``,
    ``ucx``); for the TCP schemes a connection to ``host:port`` is opened and closed again (at
    most ``timeout_s`` seconds), which finds a wrong host or port without starting Dask.

    Raises
    ------
    PasmapError
        Starting with ``--scheduler``: a malformed address, or nothing listening there.
    """
    if scheduler is None or scheduler == SYNCHRONOUS:
        return
    usage = f"expected {SYNCHRONOUS!r} or a Dask scheduler address such as tcp://127.0.0.1:8786"
    scheme, sep, rest = scheduler.partition("://")
    if not sep:
        scheme, rest = "tcp", scheduler
    if scheme not in (*_TCP_SCHEMES, "ucx"):
        raise PasmapError(f"--scheduler {scheduler!r}: unknown scheme {scheme!r}; {usage}")
    try:
        parts = urlsplit(f"//{rest}")
        host, port = parts.hostname, parts.port
    except ValueError as error:  # a port that is not a number in [0, 65535]
        raise PasmapError(f"--scheduler {scheduler!r}: {error}; {usage}") from None
    if not host or port is None or port == 0 or parts.path or parts.query or parts.fragment or parts.username:
        raise PasmapError(f"--scheduler {scheduler!r}: not a host:port address; {usage}")
    if scheme == "ucx":
        return
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as error:
        reason = error.strerror or str(error) or type(error).__name__
        raise PasmapError(f"--scheduler {scheduler}: cannot connect to {host}:{port} ({reason})") from None


def iter_tasks(
    func: Callable[[T, Any], R],
    tasks: Sequence[T],
    shared: Any,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
    desc: str = "tasks",
    unit: str = "task",
    sizes: Sequence[int] | None = None,
    threads: int | None = 1,
) -> Iterator[R]:
    """``func(task, shared)`` for each task, yielded in task order as the results come.

    Parameters
    ----------
    func : callable
        A module-level function (workers import it by name).
    tasks : sequence
        Picklable task descriptions.
    shared : object
        Picklable data every task reads (one copy per machine for local workers, scattered once to Dask).
    scheduler : str, optional
        None (local processes), ``"synchronous"`` or the address of a running Dask scheduler.
    workers : int
        Local worker processes (ignored with a scheduler).
    progress : bool
        Show a tqdm bar on stderr.
    desc, unit : str
        Label and unit of the bar.
    sizes : sequence of int, optional
        What each task counts for on the bar (for example the trials in a chunk); 1 each by default.
    threads : int or None
        BLAS/OpenMP threads of each task (1: sums in the same order on every engine). None keeps
        the libraries' default, one thread per core, as work in the main process has (k-means
        runs on one thread either way: :func:`pasmap.threads.one_openmp_thread`).

    Yields
    ------
    object
        One result per task, in task order.

    Raises
    ------
    ValueError
        With ``workers < 1``.
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    steps = list(sizes) if sizes is not None else [1] * len(tasks)
    bar = tqdm(total=sum(steps), desc=desc, unit=unit, disable=not progress, file=sys.stderr)
    try:
        local_inline = scheduler is None and (workers == 1 or len(tasks) < INLINE_BELOW)
        if scheduler == SYNCHRONOUS or local_inline or not tasks:
            for index, task in enumerate(tasks):
                yield _single_threaded(func, task, shared, threads)
                bar.update(steps[index])
        elif scheduler is None:
            for index, result in enumerate(_local_tasks(func, tasks, shared, workers, threads)):
                yield result
                bar.update(steps[index])
        else:
            yield from _dask_tasks(func, tasks, shared, scheduler, bar, steps, threads)
    finally:
        bar.close()


def run_tasks(
    func: Callable[[T, Any], R],
    tasks: Sequence[T],
    shared: Any,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
    desc: str = "tasks",
    unit: str = "task",
    sizes: Sequence[int] | None = None,
    threads: int | None = 1,
) -> list[R]:
    """``[func(task, shared) for task in tasks]`` on the chosen engine (see :func:`iter_tasks`)."""
    return list(
        iter_tasks(
            func, tasks, shared, scheduler=scheduler, workers=workers, progress=progress, desc=desc, unit=unit,
            sizes=sizes, threads=threads,
        )
    )  # fmt: skip


def _dask_tasks(
    func: Callable[[T, Any], R],
    tasks: Sequence[T],
    shared: Any,
    scheduler: str,
    bar: Any,
    steps: list[int],
    threads: int | None,
) -> Iterator[R]:
    """The tasks on the Dask cluster at ``scheduler``, yielded in task order."""
    from distributed import Client, as_completed

    try:
        client = Client(scheduler)
    except OSError as error:  # distributed's "Timed out trying to connect to ..."
        raise PasmapError(f"--scheduler {scheduler}: {error}") from None
    try:
        shared_future = client.scatter(shared, broadcast=True, hash=False)
        futures = [client.submit(_single_threaded, func, task, shared_future, threads, pure=False) for task in tasks]
        position = {future.key: i for i, future in enumerate(futures)}
        done: dict[int, Any] = {}
        following = 0
        for future in as_completed(futures):
            done[position[future.key]] = future.result()
            future.release()
            while following in done:
                yield done.pop(following)
                bar.update(steps[following])
                following += 1
    finally:
        client.close()
