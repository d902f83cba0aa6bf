"""Feasibility check: can a streaming expat reader beat a plain ``ElementTree`` parse of JAAD?

Usage::

    python benchmarks/bench_jaad_expat.py [--jaad ../shared/data/jaad/JAAD-trainval.zip] [--repeat 3]

Not the loader: lower bounds for an expat-based loader (``xml.parsers.expat``, the parser that
``ElementTree`` and ``defusedxml`` use), configured as defusedxml configures it (any DOCTYPE or
entity declaration refused, no parameter entities, no external entities), with attributes as flat
lists (``ordered_attributes``), buffered text and no name interning (``intern=None``, measured
faster). Only the box values (as a float table) and the occlusion codes of the annotation files and
the frame attributes of the vehicle and traffic files are collected: no meta data, no track ids, no
checks besides the layout test, so a loader built this way costs more. All 660 members are read
into memory once, before timing (the zip read is in no time). Printed: best CPU time of each
candidate (candidates interleaved, one call of each per round) and ``ElementTree time / time``.

- ``expat, no handlers``: expat's own tokenizing and well-formedness checks, nothing collected.
- ``expat reader, exact``: start and end handlers (a depth limit of 256, as libxml2's without
  ``huge_tree``), the occlusion text taken only when directly inside ``<attribute
  name="occlusion">``.
- ``expat reader, no end events``: the start handler only, every text appended by ``list.append``
  and the occlusion text taken as the first text after its start tag: no depth limit, and an empty
  occlusion attribute would silently take a later text, so it is not safe as a loader.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable
from itertools import chain
from typing import NoReturn
from xml.parsers import expat

import numpy as np
from bench_jaad_loader import arguments, best_of, members

FIELDS = ["frame", "keyframe", "occluded", "outside", "xbr", "xtl", "ybr", "ytl"]
OCCLUSION = ["name", "occlusion"]
CODES = {"none": 0, "part": 1, "full": 2}
MAX_DEPTH = 256


def _refuse(*_: object) -> NoReturn:
    raise ValueError("refused: DOCTYPE, entity declaration or external entity")


def _parser() -> expat.XMLParserType:
    parser = expat.ParserCreate(intern=None)
    parser.StartDoctypeDeclHandler = _refuse
    parser.EntityDeclHandler = _refuse
    parser.UnparsedEntityDeclHandler = _refuse
    parser.ExternalEntityRefHandler = _refuse
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    parser.ordered_attributes = True
    parser.buffer_text = True
    return parser


def _table(boxes: list[list[str]], occlusion: list[str]) -> tuple[np.ndarray, np.ndarray]:
    n = len(boxes)
    flat = list(chain.from_iterable(boxes))
    if flat[0::2] != FIELDS * n:
        raise ValueError("boxes not in CVAT's layout")
    values = np.array(flat[1::2], dtype=np.float64).reshape(n, len(FIELDS))
    codes = np.fromiter(map(CODES.__getitem__, occlusion), dtype=np.int8, count=n)
    return values, codes


def annotation_exact(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    parser = _parser()
    boxes: list[list[str]] = []
    occlusion: list[str] = []
    depth = 0
    wanted = 0  # the depth at which the occlusion text is expected (0: none expected)

    def start(name: str, attrs: list[str]) -> None:
        nonlocal depth, wanted
        depth += 1
        if depth > MAX_DEPTH:
            raise ValueError("excessive depth")
        wanted = 0
        if name == "attribute":
            if attrs == OCCLUSION:
                wanted = depth
                occlusion.append("")
        elif name == "box":
            boxes.append(attrs)

    def end(_: str) -> None:
        nonlocal depth, wanted
        depth -= 1
        wanted = 0

    def text(value: str) -> None:
        nonlocal wanted
        if wanted and wanted == depth:
            occlusion[-1] = value
            wanted = 0

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = text
    parser.Parse(data, True)
    return _table(boxes, occlusion)


def annotation_no_end_events(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    parser = _parser()
    boxes: list[list[str]] = []
    texts: list[str] = []
    marks: list[int] = []

    def start(name: str, attrs: list[str]) -> None:
        if name == "attribute":
            if attrs == OCCLUSION:
                marks.append(len(texts))
        elif name == "box":
            boxes.append(attrs)

    parser.StartElementHandler = start
    parser.CharacterDataHandler = texts.append
    parser.Parse(data, True)
    return _table(boxes, [texts[i] for i in marks])


def frames(data: bytes, *, end_events: bool) -> list[str]:
    parser = _parser()
    found: list[list[str]] = []
    depth = 0

    def start(name: str, attrs: list[str]) -> None:
        nonlocal depth
        depth += 1
        if depth > MAX_DEPTH:
            raise ValueError("excessive depth")
        if name == "frame":
            found.append(attrs)

    def end(_: str) -> None:
        nonlocal depth
        depth -= 1

    def start_only(name: str, attrs: list[str]) -> None:
        if name == "frame":
            found.append(attrs)

    parser.StartElementHandler = start if end_events else start_only
    if end_events:
        parser.EndElementHandler = end
    parser.Parse(data, True)
    return list(chain.from_iterable(found))[1::2]


def main() -> None:
    args = arguments(__doc__)
    with zipfile.ZipFile(args.jaad) as archive:
        names = members(archive)
        members_data = [(("/annotations/" in n), archive.read(n)) for n in names]

    def element_tree() -> None:
        for _, data in members_data:
            ET.fromstring(data)

    def bare() -> None:
        for _, data in members_data:
            _parser().Parse(data, True)

    def exact() -> None:
        for is_annotation, data in members_data:
            if is_annotation:
                annotation_exact(data)
            else:
                frames(data, end_events=True)

    def no_end_events() -> None:
        for is_annotation, data in members_data:
            if is_annotation:
                annotation_no_end_events(data)
            else:
                frames(data, end_events=False)

    candidates: dict[str, Callable[[], None]] = {
        "ElementTree.fromstring": element_tree,
        "expat, no handlers": bare,
        "expat reader, exact": exact,
        "expat reader, no end events": no_end_events,
    }
    best = {name: cpu for name, (_, cpu) in best_of(candidates, args.repeat).items()}
    base = best["ElementTree.fromstring"]
    print(f"{len(names)} XML files in memory, CPU time, best of {args.repeat}")
    for name, seconds in best.items():
        print(f"  {name:32s} {seconds:7.3f}s  ElementTree / this {base / seconds:5.2f}x")


if __name__ == "__main__":
    main()
