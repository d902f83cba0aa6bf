"""``pasmap.allocator``: freed mid-sized blocks are reused from the heap instead of mapped anew."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

from pasmap import allocator

_GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# Allocate, touch and free an 8 MiB array 40 times, beside a small array that stays; print the
# minor page faults the loop took.
_LOOP = """
import resource, sys
import numpy as np
from pasmap.allocator import keep_freed_memory
if sys.argv[1] == "keep":
    assert keep_freed_memory()
keep = np.ones(1000)
np.ones(1 << 20)  # a first block of the same size, mapped before the count starts
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(40):
    block = np.ones(1 << 20)
    del block
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not _GLIBC, reason="glibc only")
def test_a_block_freed_and_allocated_again_is_not_mapped_again():
    faults = int(
        subprocess.run([sys.executable, "-c", _LOOP, "keep"], capture_output=True, text=True, check=True).stdout
    )
    pages_per_block = (8 << 20) // 4096
    # Mapped anew each time, the loop would fault about 40 blocks' pages in.
    assert faults < 2 * pages_per_block, faults


@pytest.mark.skipif(not _GLIBC, reason="glibc only")
def test_it_may_be_called_again():
    assert allocator.keep_freed_memory() and allocator.keep_freed_memory()


def test_elsewhere_it_does_nothing(monkeypatch):
    monkeypatch.setattr(allocator.platform, "system", lambda: "Darwin")
    assert allocator.keep_freed_memory() is False


@pytest.mark.parametrize("call", [allocator.keep_freed_memory, allocator.release_freed_memory])
def test_a_c_library_without_mallopt_or_malloc_trim_is_left_alone(monkeypatch, call):
    monkeypatch.setattr(allocator.platform, "system", lambda: "Linux")
    monkeypatch.setattr(allocator.platform, "libc_ver", lambda: ("glibc", "2.36"))

    class Bare:
        def __init__(self, name):
            pass

    monkeypatch.setattr(allocator.ctypes, "CDLL", Bare)
    assert call() is False


def test_the_engine_workers_and_the_command_keep_freed_memory():
    import inspect

    from pasmap import cli
    from pasmap.experiments import engine

    assert "keep_freed_memory()" in inspect.getsource(cli.main)
    assert "keep_freed_memory()" in inspect.getsource(engine._in_worker)


# Keep freed memory, allocate 60,000 small arrays (about 80 MB, from the heap), keep every
# hundredth and free the rest: the freed pages stay resident until released. Print the resident
# anonymous memory [KiB] before and after the release, and what the release returned.
_RELEASE = """
import numpy as np
from pasmap.allocator import keep_freed_memory, release_freed_memory
def anon_kib():
    for line in open("/proc/self/status"):
        if line.startswith("RssAnon:"):
            return int(line.split()[1])
assert keep_freed_memory()
blocks = [np.ones(170) for _ in range(60_000)]
kept = blocks[::100]
del blocks
before = anon_kib()
released = release_freed_memory()
print(before, anon_kib(), released)
"""


@pytest.mark.skipif(not _GLIBC, reason="glibc only")
def test_freed_blocks_inside_the_heap_are_given_back_on_release():
    before, after, released = subprocess.run(
        [sys.executable, "-c", _RELEASE], capture_output=True, text=True, check=True
    ).stdout.split()
    assert released == "True"
    # About 80 MB were freed inside the heap, between blocks still held: most of it goes.
    assert int(before) - int(after) > 40_000, (before, after)


def test_release_elsewhere_does_nothing(monkeypatch):
    monkeypatch.setattr(allocator.platform, "system", lambda: "Darwin")
    assert allocator.release_freed_memory() is False
