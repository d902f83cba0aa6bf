"""Run a grid of independent tasks on Dask distributed, or serially, with results in task order.

The model-selection and evaluation grids (sensor model x history x k x seed, chunks of test trials)
are lists of tasks ``func(task, shared)``: ``shared`` is sent once to every worker
(``Client.scatter(..., broadcast=True)``), each task is one ``Client.submit``, and progress is a
tqdm bar over ``distributed.as_completed``. Results come back in the order of the tasks, whatever
order they finish in, so the outcome does not depend on the engine:

* ``scheduler=None``: a :class:`distributed.LocalCluster` on this machine (``workers`` processes,
  one thread each);
* ``scheduler="synchronous"``: a plain loop in this process (no Dask), the reference;
* ``scheduler="tcp://host:8786"`` (any address): the same tasks on a running Dask cluster, whose
  workers must have pasmap installed.

:func:`check_scheduler` checks an address before any work (its form, then that something listens
there), so that a typo does not surface only after the simulation.

Every task runs with BLAS and OpenMP limited to one thread (``threadpoolctl``), so that sums are
taken in the same order on every engine and results are bit-identical to the serial run.
"""

from __future__ import annotations

import logging
import socket
import sys
from collections.abc import Callable, Sequence
from typing import Any, TypeVar
from urllib.parse import urlsplit

from threadpoolctl import threadpool_limits
from tqdm import tqdm

from pasmap.errors import PasmapError

__all__ = ["SYNCHRONOUS", "check_scheduler", "run_tasks"]

#: ``scheduler`` value that runs the tasks in this process, one after the other.
SYNCHRONOUS = "synchronous"
#: Dask address schemes reached over TCP (``ucx`` is accepted but not probed).
_TCP_SCHEMES = ("tcp", "tls", "ws", "wss")

T = TypeVar("T")
R = TypeVar("R")


def _single_threaded(func: Callable[[T, Any], R], task: T, shared: Any) -> R:
    with threadpool_limits(limits=1):
        return func(task, shared)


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


def run_tasks(
    func: Callable[[T, Any], R],
    tasks: Sequence[T],
    shared: Any,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
    desc: str = "tasks",
) -> list[R]:
    """``[func(task, shared) for task in tasks]``, on the chosen engine.

    Parameters
    ----------
    func : callable
        A module-level function (workers import it by name).
    tasks : sequence
        Picklable task descriptions.
    shared : object
        Data every task reads (sent once per worker).
    scheduler : str, optional
        None (a local cluster), ``"synchronous"`` or the address of a running scheduler.
    workers : int
        Worker processes of the local cluster.
    progress : bool
        Show a tqdm bar on stderr.
    desc : str
        Label of the bar.

    Returns
    -------
    list
        One result per task, in task order.
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    bar = tqdm(total=len(tasks), desc=desc, unit="task", disable=not progress, file=sys.stderr)
    try:
        if scheduler == SYNCHRONOUS or not tasks:
            results = []
            for task in tasks:
                results.append(_single_threaded(func, task, shared))
                bar.update(1)
            return results
        from distributed import Client, LocalCluster, as_completed

        if scheduler is None:
            cluster: Any = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                # No dashboard; its bare HTTP server on a free port, not 8787 (a warning when taken).
                scheduler_kwargs={"dashboard_address": ":0"},
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        else:
            cluster = None
            try:
                client = Client(scheduler)
            except OSError as error:  # distributed's "Timed out trying to connect to ..."
                raise PasmapError(f"--scheduler {scheduler}: {error}") from None
        try:
            shared_future = client.scatter(shared, broadcast=True, hash=False)
            futures = [client.submit(_single_threaded, func, task, shared_future, pure=False) for task in tasks]
            position = {future.key: i for i, future in enumerate(futures)}
            out: list[Any] = [None] * len(tasks)
            for future in as_completed(futures):
                out[position[future.key]] = future.result()
                future.release()
                bar.update(1)
            return out
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    finally:
        bar.close()
