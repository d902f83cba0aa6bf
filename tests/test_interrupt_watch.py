"""The Ctrl-C watcher acts on a SIGINT only, not on any record the wait returns."""

from __future__ import annotations

import signal
import threading

from pasmap.experiments import interrupt


def _record(signo: int) -> signal.struct_siginfo:
    # What a stopped and continued process's wait returned: no signal, the rest uninitialised.
    return signal.struct_siginfo((signo, -1009086039, 0, -614807440, 21922, -1014496096, 94157953222768))


def test_only_a_sigint_record_is_an_interrupt():
    assert interrupt._is_interrupt(_record(signal.SIGINT))
    assert not interrupt._is_interrupt(_record(0))
    assert not interrupt._is_interrupt(None)


def test_the_watcher_goes_on_past_an_empty_record(monkeypatch):
    done = threading.Event()
    returned = iter([_record(0), None, _record(0)])

    def wait(signals, timeout):
        value = next(returned, None)
        if value is None and not done.is_set():
            done.set()  # after the second wait the command has finished
        return value

    acted = []
    monkeypatch.setattr(interrupt.signal, "sigtimedwait", wait)
    monkeypatch.setattr(interrupt, "_finish", lambda cleanup, silence: acted.append("finish"))
    monkeypatch.setattr(interrupt.os, "_exit", lambda status: acted.append(status))
    interrupt._watch(done, lambda: None)
    assert acted == []


def test_the_watcher_acts_on_a_sigint(monkeypatch):
    done = threading.Event()
    acted = []
    monkeypatch.setattr(interrupt.signal, "sigtimedwait", lambda signals, timeout: _record(signal.SIGINT))
    monkeypatch.setattr(interrupt, "_finish", lambda cleanup, silence: acted.append("finish"))

    def leave(status):
        acted.append(status)
        done.set()

    monkeypatch.setattr(interrupt.os, "_exit", leave)
    monkeypatch.setattr(interrupt, "_interrupted", threading.Event())
    interrupt._watch(done, lambda: None)
    assert acted == ["finish", interrupt.EXIT_INTERRUPTED]
