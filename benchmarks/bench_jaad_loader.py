"""Benchmark: ``pasmap.datasets.load_jaad`` against plain ``ElementTree.parse`` of the same files.

Usage::

    python benchmarks/bench_jaad_loader.py [--jaad ../shared/data/jaad/JAAD-trainval.zip] [--repeat 3]

Everything is measured in the same run on the same machine (best of ``--repeat``), as wall-clock
time and as this process's CPU time (on a shared machine the CPU time is the steadier of the two:
other processes' load inflates the wall clock); the printed ratios are ``ElementTree time / loader
time`` (above 1: the loader is faster). The baseline only parses the
XML (``annotations/``, ``annotations_vehicle/``, ``annotations_traffic/`` of every video) and builds
no records, so it is a lower bound on what any ElementTree-based loader (such as the official
``jaad_data.py``) costs. The zip is extracted to a temporary folder for the folder measurements;
nothing is written beside the data.
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import time
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable
from pathlib import Path

from pasmap.datasets import load_jaad

DEFAULT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "jaad" / "JAAD-trainval.zip"
SUBDIRS = ("annotations/", "annotations_vehicle/", "annotations_traffic/")


def members(archive: zipfile.ZipFile) -> list[str]:
    """The annotation, vehicle and traffic XML files of the zip, sorted."""
    return sorted(n for n in archive.namelist() if n.endswith(".xml") and any(f"/{s}" in n for s in SUBDIRS))


def best_of(candidates: dict[str, Callable[[], object]], repeat: int) -> dict[str, tuple[float, float]]:
    """Best wall-clock and best CPU time [s] of each candidate over ``repeat`` rounds.

    The candidates run interleaved (one call of each per round), so that a change in the machine's
    load during the run affects all of them alike.
    """
    wall: dict[str, list[float]] = {name: [] for name in candidates}
    cpu: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(repeat):
        for name, fn in candidates.items():
            gc.collect()
            start, start_cpu = time.perf_counter(), time.process_time()
            fn()
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    return {name: (min(wall[name]), min(cpu[name])) for name in candidates}


def arguments(doc: str) -> argparse.Namespace:
    """``--jaad`` (an existing zip) and ``--repeat`` of a JAAD benchmark described by ``doc``."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--jaad", type=Path, default=DEFAULT, help="the JAAD annotation zip")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    if not args.jaad.is_file():
        raise SystemExit(f"{args.jaad} not found (pass --jaad)")
    return args


def main() -> None:
    args = arguments(__doc__)

    with tempfile.TemporaryDirectory(prefix="pasmap-bench-") as tmp:
        with zipfile.ZipFile(args.jaad) as archive:
            names = members(archive)
            archive.extractall(tmp, members=names + [n for n in archive.namelist() if "split_ids/" in n])
        folder = Path(tmp)
        files = [folder / n for n in names]
        n_videos = sum("/annotations/" in n for n in names)

        def et_folder() -> None:
            for path in files:
                ET.parse(path)

        def et_zip() -> None:
            with zipfile.ZipFile(args.jaad) as archive:
                for name in names:
                    with archive.open(name) as handle:
                        ET.parse(handle)

        cache = Path(tmp) / "cache"
        load_jaad(args.jaad, cache=True, cache_dir=cache)  # fill the cache once
        timings = best_of(
            {
                "ElementTree.parse, folder": et_folder,
                "ElementTree.parse, zip": et_zip,
                "load_jaad, folder": lambda: load_jaad(folder),
                "load_jaad, zip": lambda: load_jaad(args.jaad),
                "load_jaad, zip, warm npz cache": lambda: load_jaad(args.jaad, cache=True, cache_dir=cache),
            },
            args.repeat,
        )
    print(f"{n_videos} videos, {len(names)} XML files, best of {args.repeat}")
    print(f"  {'':40s} {'wall':>8s} {'CPU':>8s}")
    for label, (wall, cpu) in timings.items():
        print(f"  {label:40s} {wall:7.3f}s {cpu:7.3f}s")
    print("ratios (ElementTree.parse time / loader time, same source), wall / CPU:")
    for label, base, ours in (
        ("folder", "ElementTree.parse, folder", "load_jaad, folder"),
        ("zip", "ElementTree.parse, zip", "load_jaad, zip"),
        ("zip, warm cache", "ElementTree.parse, zip", "load_jaad, zip, warm npz cache"),
    ):
        (bw, bc), (ow, oc) = timings[base], timings[ours]
        print(f"  {label:18s} {bw / ow:6.2f}x / {bc / oc:6.2f}x")


if __name__ == "__main__":
    main()
