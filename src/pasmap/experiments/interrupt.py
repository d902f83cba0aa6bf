"""Ctrl-C for the ``pasmap`` commands: one line, exit status 130, no worker left, no partial output.

A terminal sends SIGINT to every process of the foreground job: the command and the worker
processes it started (a process pool, a local Dask cluster). Left to themselves, each worker
prints its own ``KeyboardInterrupt`` traceback, a pool can hang on its way down and an output
folder is left half written. :func:`exit_on_interrupt` makes the command process the only one that
acts on it:

- while the command runs, SIGINT is blocked in its threads, so every thread and every worker
  process started meanwhile inherits the block and a Ctrl-C does nothing to them; the
  multiprocessing resource tracker is started first, because starting it later unblocks SIGINT in
  the thread that starts it;
- a watcher thread waits for the signal; on it, progress bars are cleared, ``pasmap: interrupted``
  is printed, whatever else this process would print is silenced, the worker processes (children
  and their children) are terminated, ``cleanup`` removes what the run wrote, and the process
  exits at once with status 130 (the main thread may be deep in a computation or waiting on a
  worker that is gone; it is not unwound). That exit runs no finalizer, so the folders the run
  keeps its work in under ``TMPDIR`` (:func:`pasmap.scratch.remove_all`) are removed first.

Where SIGINT cannot be blocked (another platform, or not the main thread) the ``KeyboardInterrupt``
unwinds the command and :func:`handle_keyboard_interrupt` does the same, except the exit.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator

__all__ = ["EXIT_INTERRUPTED", "MESSAGE", "close_progress_bars", "exit_on_interrupt", "handle_keyboard_interrupt"]

#: Exit status of an interrupted command (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130
#: The one line an interrupted command prints.
MESSAGE = "pasmap: interrupted"
#: How often the watcher checks whether the command has finished [s].
_POLL_S = 0.1
#: How long a Dask nanny may take to restart a worker it lost [s].
_RESTART_S = 0.3
#: How long terminated workers get to exit before they are killed [s].
_GRACE_S = 3.0

_interrupted = threading.Event()


def close_progress_bars(*, clear: bool = False) -> None:
    """Close every open tqdm bar (``clear``: erase it from the terminal), so a message starts a line.

    Does nothing when tqdm was never imported.
    """
    module = sys.modules.get("tqdm")
    if module is None:
        return
    for bar in list(getattr(module.tqdm, "_instances", ())):
        with contextlib.suppress(Exception):
            if clear:
                bar.leave = False
            bar.close()


def _can_block() -> bool:
    return hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()


def _start_resource_tracker() -> None:
    # ensure_running() blocks SIGINT around the start and then *unblocks* it in the calling thread;
    # started now, before the block, it is already running when a pool or a cluster asks for it.
    with contextlib.suppress(Exception):
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()


def _resource_tracker_pid() -> int | None:
    module = sys.modules.get("multiprocessing.resource_tracker")
    tracker = getattr(module, "_resource_tracker", None)
    return getattr(tracker, "_pid", None)


def _stop_resource_tracker() -> None:
    """Close this process's end of the tracker's pipe and reap it (it exits on end of file)."""
    import time

    module = sys.modules.get("multiprocessing.resource_tracker")
    tracker = getattr(module, "_resource_tracker", None)
    fd, pid = getattr(tracker, "_fd", None), getattr(tracker, "_pid", None)
    if fd is None or pid is None:
        return
    os.close(fd)
    tracker._fd = None  # type: ignore[union-attr]
    deadline = time.monotonic() + _GRACE_S
    while time.monotonic() < deadline:
        if os.waitpid(pid, os.WNOHANG)[0]:
            return
        time.sleep(0.02)


def _stop_workers() -> None:
    """Terminate every descendant process (a Dask nanny restarts one: repeat until none comes back).

    The resource tracker is left alone: it ignores signals by design and exits, cleaning up, when
    this process has gone.
    """
    import time

    import psutil

    tracker = _resource_tracker_pid()
    me = psutil.Process()
    quiet_rounds = 0
    for _ in range(20):
        try:
            workers = [p for p in me.children(recursive=True) if p.pid != tracker]
        except psutil.Error:
            return
        if not workers:
            quiet_rounds += 1
            if quiet_rounds == 2:  # none twice, a restart's time apart
                return
            time.sleep(_RESTART_S)
            continue
        quiet_rounds = 0
        for process in workers:
            with contextlib.suppress(psutil.Error):
                process.terminate()
        _, alive = psutil.wait_procs(workers, timeout=_GRACE_S)
        for process in alive:
            with contextlib.suppress(psutil.Error):
                process.kill()
        psutil.wait_procs(alive, timeout=_GRACE_S)


def _silence() -> None:
    """Send what this process still prints to /dev/null (tracebacks of threads whose workers died)."""
    threading.excepthook = lambda _args: None
    sys.excepthook = lambda *_args: None
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    for fd in (1, 2):
        with contextlib.suppress(OSError):
            os.dup2(devnull, fd)


def _finish(cleanup: Callable[[], None], *, silence: bool) -> None:
    """Everything an interrupt does except the exit: message, (silence), workers, cleanup."""
    close_progress_bars(clear=True)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    with contextlib.suppress(OSError):
        os.write(2, (MESSAGE + "\n").encode())
    if silence:
        _silence()
    with contextlib.suppress(Exception):
        _stop_workers()
    with contextlib.suppress(Exception):
        # Unlink the pools' semaphores now (the resource tracker would warn about them at exit);
        # priority >= 0 leaves out the joins of queue threads that may never end.
        from multiprocessing import util

        util._run_finalizers(0)  # type: ignore[attr-defined]
    with contextlib.suppress(Exception):
        _stop_resource_tracker()
    with contextlib.suppress(Exception):
        cleanup()
    _remove_scratch_folders()


def _remove_scratch_folders() -> None:
    """The folders the run keeps its work in under ``TMPDIR`` (:mod:`pasmap.scratch`): an exit by
    :func:`os._exit` runs no finalizer that would remove them."""
    with contextlib.suppress(Exception):
        from pasmap import scratch

        scratch.remove_all()


def _is_interrupt(info: object) -> bool:
    """Whether what ``signal.sigtimedwait`` returned is a SIGINT.

    Not just "not None": while a debugger or a sampling profiler (py-spy) stops the process
    through ptrace, the wait can return a record with ``si_signo`` 0 and the other fields
    uninitialised, and the run must go on.
    """
    return info is not None and getattr(info, "si_signo", None) == signal.SIGINT


def _watch(done: threading.Event, cleanup: Callable[[], None]) -> None:
    while not done.is_set():
        if _is_interrupt(signal.sigtimedwait({signal.SIGINT}, _POLL_S)):
            _interrupted.set()
            _finish(cleanup, silence=True)
            with contextlib.suppress(Exception):
                cleanup()  # again: the main thread may have written one more file meanwhile
            _remove_scratch_folders()
            os._exit(EXIT_INTERRUPTED)


def handle_keyboard_interrupt(cleanup: Callable[[], None]) -> int:
    """For a ``KeyboardInterrupt`` that reached the caller: message, workers, cleanup; returns 130."""
    if _interrupted.is_set():  # the watcher is ending the process; do not race it to the exit
        threading.Event().wait()
    _finish(cleanup, silence=False)
    return EXIT_INTERRUPTED


@contextlib.contextmanager
def exit_on_interrupt(cleanup: Callable[[], None]) -> Iterator[None]:
    """Run the body so that Ctrl-C ends the process cleanly (see the module docstring).

    A ``KeyboardInterrupt`` (where SIGINT cannot be blocked, or one raised by code) passes
    through; the caller hands it to :func:`handle_keyboard_interrupt`.

    Parameters
    ----------
    cleanup : callable
        Removes what the interrupted run wrote; called once the workers are stopped.
    """
    if not _can_block():
        yield
        return
    _start_resource_tracker()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    done = threading.Event()
    watcher = threading.Thread(target=_watch, args=(done, cleanup), name="pasmap-interrupt", daemon=True)
    watcher.start()
    try:
        yield
    except BaseException:
        if _interrupted.is_set():  # the watcher is ending the process; do not race it to the exit
            threading.Event().wait()
        raise
    finally:
        done.set()
        watcher.join()
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
