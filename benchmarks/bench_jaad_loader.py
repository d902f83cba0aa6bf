"""Benchmark: ``pasmap.datasets.load_jaad`` against plain ``ElementTree.parse`` of the same files.

Usage::

    python benchmarks/bench_jaad_loader.py [--jaad ../shared/data/jaad/JAAD-trainval.zip] [--repeat 3]

Everything is measured in the same run on the same machine (best of ``--repeat``); the printed ratios
are ``ElementTree time / loader time`` (above 1: the loader is faster). The baseline only parses the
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

DEFAULT = (
    Path(__file__).resolve().parents[1].parent / "shared" / "data" / "jaad" / "JAAD-trainval.zip"
)
SUBDIRS = ("annotations/", "annotations_vehicle/", "annotations_traffic/")


def _members(archive: zipfile.ZipFile) -> list[str]:
    return sorted(
        n for n in archive.namelist() if n.endswith(".xml") and any(f"/{s}" in n for s in SUBDIRS)
    )


def best_of(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        gc.collect()
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jaad", type=Path, default=DEFAULT, help="the JAAD annotation zip")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    if not args.jaad.is_file():
        raise SystemExit(f"{args.jaad} not found (pass --jaad)")

    with tempfile.TemporaryDirectory(prefix="pasmap-bench-") as tmp:
        with zipfile.ZipFile(args.jaad) as archive:
            names = _members(archive)
            archive.extractall(
                tmp, members=names + [n for n in archive.namelist() if "split_ids/" in n]
            )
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
        timings = {
            "ElementTree.parse, folder": best_of(et_folder, args.repeat),
            "ElementTree.parse, zip": best_of(et_zip, args.repeat),
            "load_jaad, folder": best_of(lambda: load_jaad(folder), args.repeat),
            "load_jaad, zip": best_of(lambda: load_jaad(args.jaad), args.repeat),
            "load_jaad, zip, warm npz cache": best_of(
                lambda: load_jaad(args.jaad, cache=True, cache_dir=cache), args.repeat
            ),
        }
    print(f"{n_videos} videos, {len(names)} XML files, best of {args.repeat}")
    for label, seconds in timings.items():
        print(f"  {label:40s} {seconds:7.3f} s")
    base_f, base_z = timings["ElementTree.parse, folder"], timings["ElementTree.parse, zip"]
    print("ratios (ElementTree.parse time / loader time, same source):")
    print(f"  folder:            {base_f / timings['load_jaad, folder']:.2f}x")
    print(f"  zip:               {base_z / timings['load_jaad, zip']:.2f}x")
    print(f"  zip, warm cache:   {base_z / timings['load_jaad, zip, warm npz cache']:.2f}x")


if __name__ == "__main__":
    main()
