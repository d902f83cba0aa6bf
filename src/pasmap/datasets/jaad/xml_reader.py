"""Reading one JAAD XML file (annotation, vehicle or traffic) safely into arrays.

One parser for every file: lxml configured so that nothing outside the document is ever read and no
entity is ever expanded (``resolve_entities=False, no_network=True, load_dtd=False,
huge_tree=False``), and any document type declaration is refused outright, so no entity can even be
declared. ``huge_tree=False`` keeps libxml2's limits on depth and text size.

Values are pulled out of the parsed tree in bulk and checked as arrays: the boxes' attribute names
and values through ``map`` over lxml's element methods (no Python frame per box), the occlusion tags
and the frames' attributes through compiled XPath. Only when a check fails does a per-element walk
run, to name the element and the value at fault; every error is a
:class:`~pasmap.errors.DataFormatError` whose message starts with the file.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain
from typing import NoReturn

import numpy as np
from lxml import etree
from lxml.etree import _Element
from numpy.typing import NDArray

from pasmap.datasets.jaad.records import (
    ACTION_CODES,
    LABEL_CODES,
    LIGHT_CODES,
    OCCLUSION_CODES,
)
from pasmap.errors import DataFormatError

__all__ = ["AnnotationMeta", "BoxColumns", "read_annotation", "read_traffic", "read_vehicle"]

_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False)
_DOCTYPE = re.compile(rb"<!DOCTYPE\s*([^\s\[>]*)")
_POSITION_SUFFIX = re.compile(r", line \d+, column \d+$")


# --------------------------------------------------------------------------------------------------
# Parsing.


def _refuse_doctype(where: str, name: str) -> NoReturn:
    raise DataFormatError(
        f"{where}: refusing XML with a document type declaration <!DOCTYPE {name}> "
        "(entities are not allowed in JAAD annotations)"
    )


def _byte_offset(data: bytes, line: int, column: int) -> int:
    start = 0
    for _ in range(max(line - 1, 0)):
        found = data.find(b"\n", start)
        if found < 0:
            break
        start = found + 1
    return min(start + max(column - 1, 0), len(data))


def parse(data: bytes, where: str) -> _Element:
    """The root element of a document; refuses DTDs; names the file and position when malformed.

    Raises
    ------
    DataFormatError
        On a document type declaration (in any encoding), or when the document is not well-formed
        (also: deeper than 256 levels, or a text node over 10 MB, libxml2's non-huge limits).
    """
    at = data.find(b"<!DOCTYPE")  # a plain byte search; the pattern only names what it found
    if at >= 0:  # before parsing: a hostile DTD never reaches the parser
        doctype = _DOCTYPE.match(data, at)
        name = doctype.group(1) if doctype is not None else b""
        _refuse_doctype(where, name.decode("ascii", errors="replace"))
    try:
        root = etree.fromstring(data, _PARSER)
    except etree.XMLSyntaxError as error:
        line, column = error.position
        # libxml2 reports the column just after the offending markup
        start = data.rfind(b"<", 0, _byte_offset(data, line, column))
        tag = re.match(rb"</?([A-Za-z_][\w.-]*)", data[start:]) if start >= 0 else None
        near = f" near <{tag.group(1).decode()}>" if tag else ""
        message = _POSITION_SUFFIX.sub("", str(error.msg or error))
        raise DataFormatError(f"{where}: malformed XML{near}: {message} (line {line}, column {column})") from None
    except (etree.LxmlError, ValueError) as error:
        raise DataFormatError(f"{where}: cannot parse XML ({error})") from None
    info = root.getroottree().docinfo
    if info.doctype or info.internalDTD is not None:  # a DTD the byte scan missed (UTF-16, ...)
        _refuse_doctype(where, str(info.root_name))
    return root


def _xpath(expression: str) -> etree.XPath:
    return etree.XPath(expression, smart_strings=False)


# --------------------------------------------------------------------------------------------------
# Annotation file: meta data and boxes.

#: Box attributes, in the order of the value table's columns (alphabetical, as CVAT writes them).
_FIELDS = ("frame", "keyframe", "occluded", "outside", "xbr", "xtl", "ybr", "ytl")
_FIELD_VALUES = {name: _xpath(f"track/box/@{name}") for name in _FIELDS}
_FIELD_LIST = list(_FIELDS)
#: The first occlusion attribute of each box and its first text node: at most one string per box.
_OCCLUSION_VALUES = _xpath('track/box/attribute[@name="occlusion"][1]/text()[1]')


@dataclass
class AnnotationMeta:
    """The ``meta/task`` part of an annotation file."""

    video_id: str
    width_px: int
    height_px: int
    n_frames: int
    time_of_day: str
    weather: str
    location: str


@dataclass
class BoxColumns:
    """Every box of an annotation file as columns (``outside`` boxes included)."""

    track_ids: list[str]
    track_labels: list[int]
    frame: NDArray[np.int32]
    track: NDArray[np.int32]
    occlusion: NDArray[np.int8]
    occluded: NDArray[np.bool_]
    outside: NDArray[np.bool_]
    ltrb_px: NDArray[np.float64]


def _text(root: _Element, path: str, where: str, *, required: bool = True) -> str:
    node = root.find(path)
    if node is None or node.text is None or not node.text.strip():
        if not required:
            return ""
        raise DataFormatError(f"{where}: missing element <{path.split('/')[-1]}> ({path})")
    return node.text.strip()


def _int(text: str, where: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise DataFormatError(f"{where}: {what} is not an integer: {text!r}") from None


def _parse_meta(root: _Element, where: str) -> AnnotationMeta:
    if root.tag != "annotations":
        raise DataFormatError(f"{where}: root element is <{root.tag}>, expected <annotations>")
    task = "meta/task/"
    width = _int(_text(root, task + "original_size/width", where), where, "<width>")
    height = _int(_text(root, task + "original_size/height", where), where, "<height>")
    n_frames = _int(_text(root, task + "size", where), where, "<size>")
    if width <= 0 or height <= 0:
        raise DataFormatError(f"{where}: <original_size> must be positive, got {width}x{height}")
    if n_frames <= 0:
        raise DataFormatError(f"{where}: <size> must be positive, got {n_frames}")
    attrs = task + "video_attributes/"
    return AnnotationMeta(
        video_id=_text(root, task + "name", where),
        width_px=width,
        height_px=height,
        n_frames=n_frames,
        time_of_day=_text(root, attrs + "time_of_day", where, required=False),
        weather=_text(root, attrs + "weather", where, required=False),
        location=_text(root, attrs + "location", where, required=False),
    )


def _tracks(root: _Element, where: str) -> tuple[list[str], list[int], list[int], list[_Element]]:
    """Track ids (of each track's first box), label codes, box counts and all boxes in order."""
    ids: list[str] = []
    labels: list[int] = []
    counts: list[int] = []
    boxes: list[_Element] = []
    for t_index, track in enumerate(root.iterchildren("track")):
        label = track.get("label")
        if label is None or label not in LABEL_CODES:
            raise DataFormatError(
                f"{where}: <track> #{t_index} has label {label!r}; expected one of {sorted(LABEL_CODES)}"
            )
        track_boxes = list(track.iterchildren("box"))
        if not track_boxes:
            raise DataFormatError(f"{where}: <track label={label!r}> #{t_index} has no <box>")
        id_node = track_boxes[0].find("attribute[@name='id']")
        if id_node is None or not (id_node.text or "").strip():
            raise DataFormatError(
                f'{where}: first <box> of <track label={label!r}> #{t_index} has no <attribute name="id">'
            )
        ids.append(id_node.text.strip())
        labels.append(LABEL_CODES[label])
        counts.append(len(track_boxes))
        boxes += track_boxes
    return ids, labels, counts, boxes


def _diagnose_boxes(root: _Element, ids: list[str], where: str) -> NoReturn:
    """Walk the boxes one by one and raise the error that the bulk checks found."""
    for t_index, track in enumerate(root.iterfind("track")):
        for b_index, box in enumerate(track.iterfind("box")):
            element = f"<box> #{b_index} (frame={box.get('frame')!r}) of track {ids[t_index]!r}"
            row = []
            for name in _FIELDS:
                text = box.get(name)
                if text is None:
                    raise DataFormatError(f"{where}: {element} is missing attribute {name!r}")
                try:
                    row.append(float(text))
                except ValueError:
                    raise DataFormatError(f"{where}: {element} attribute {name!r} is not a number: {text!r}") from None
            if row[0] != int(row[0]) or not all(v in (0.0, 1.0) for v in row[1:4]):
                raise DataFormatError(
                    f"{where}: {element}: frame must be an integer and keyframe/occluded/outside 0 or 1"
                )
            node = box.find("attribute[@name='occlusion']")
            value = (node.text or "").strip() if node is not None else None
            if value is None or value not in OCCLUSION_CODES:
                raise DataFormatError(
                    f'{where}: {element} has <attribute name="occlusion"> {value!r}; expected none, part or full'
                )
    raise DataFormatError(f"{where}: inconsistent <box> elements")  # pragma: no cover


def _as_floats(texts: list[str]) -> NDArray[np.float64] | None:
    try:
        return np.array(texts, dtype=np.float64)
    except ValueError:
        try:  # numpy's parser is stricter than float() in a few spellings
            return np.array([float(t) for t in texts], dtype=np.float64)
        except ValueError:
            return None


def _code_array(values: list[str], mapping: dict[str, int], *, strip: bool) -> NDArray[np.int8]:
    """Codes of ``values`` (-1 where a value is not in ``mapping``).

    Each distinct value is looked up once; the per-value step is a C-level dict lookup.
    """
    table = {v: mapping.get(v.strip() if strip else v, -1) for v in set(values)}
    return np.fromiter(map(table.__getitem__, values), dtype=np.int8, count=len(values))


def _box_values(root: _Element, boxes: list[_Element]) -> NDArray[np.float64] | None:
    """The (n, 8) table of box attributes, or ``None`` when one is missing or not a number."""
    n = len(boxes)
    if n == 0:
        return np.zeros((0, len(_FIELDS)))
    # When every box has exactly _FIELDS, in that order, the boxes' values in order tile the table.
    # map() over the element methods keeps the per-box step in C (no Python frame per box).
    if all(map(_FIELD_LIST.__eq__, map(_Element.keys, boxes))):
        values = _as_floats(list(chain.from_iterable(map(_Element.values, boxes))))
        return None if values is None else values.reshape(n, len(_FIELDS))
    columns = []
    for name in _FIELDS:  # attributes in another order (or extra ones): one query per name
        texts = _FIELD_VALUES[name](root)
        column = _as_floats(texts) if len(texts) == n else None
        if column is None:
            return None
        columns.append(column)
    return np.stack(columns, axis=1)


def _boxes(root: _Element, where: str) -> BoxColumns:
    ids, labels, counts, boxes = _tracks(root, where)
    n = len(boxes)
    values = _box_values(root, boxes)
    if values is None:
        _diagnose_boxes(root, ids, where)
    occlusion = _code_array(_OCCLUSION_VALUES(root), OCCLUSION_CODES, strip=True)
    flags = values[:, 1:4]
    if (
        occlusion.shape != (n,)
        or (occlusion < 0).any()
        or not np.all((flags == 0) | (flags == 1))
        or not np.all(values[:, 0] == np.round(values[:, 0]))
    ):
        _diagnose_boxes(root, ids, where)
    return BoxColumns(
        track_ids=ids,
        track_labels=labels,
        frame=values[:, 0].astype(np.int32),
        track=np.repeat(np.arange(len(counts), dtype=np.int32), counts),
        occlusion=occlusion,
        occluded=values[:, 2] == 1,
        outside=values[:, 3] == 1,
        ltrb_px=values[:, [5, 7, 4, 6]],
    )


def _validate_boxes(columns: BoxColumns, meta: AnnotationMeta, where: str) -> None:
    """Refuse boxes that would give silently wrong samples (bad frame, empty or inverted box)."""
    ltrb = columns.ltrb_px
    checks = (
        (
            (columns.frame < 0) | (columns.frame >= meta.n_frames),
            f"frame outside 0..{meta.n_frames - 1}",
        ),
        (~np.isfinite(ltrb).all(axis=1), "a non-finite coordinate"),
        (ltrb[:, 3] <= ltrb[:, 1], "non-positive height (ybr <= ytl)"),
        (ltrb[:, 2] < ltrb[:, 0], "negative width (xbr < xtl)"),
    )
    for bad, what in checks:
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            x0, y0, x1, y1 = ltrb[i]
            raise DataFormatError(
                f'{where}: <box frame="{columns.frame[i]}"> of track '
                f"{columns.track_ids[columns.track[i]]!r} has {what} "
                f"(xtl={x0}, ytl={y0}, xbr={x1}, ybr={y1})"
            )


def read_annotation(data: bytes, where: str) -> tuple[AnnotationMeta, BoxColumns]:
    """Meta data and boxes of an ``annotations/video_NNNN.xml`` document.

    Parameters
    ----------
    data : bytes
        The file's content.
    where : str
        The file's location, the first thing in every error message.

    Raises
    ------
    DataFormatError
        Naming the file and the element at fault.
    """
    root = parse(data, where)
    meta = _parse_meta(root, where)
    columns = _boxes(root, where)
    _validate_boxes(columns, meta, where)
    return meta, columns


# --------------------------------------------------------------------------------------------------
# Vehicle and traffic files: one <frame> per video frame.

_FRAME_IDS = _xpath(".//frame/@id")
_COUNT_FRAMES = _xpath("count(.//frame)")
_FRAME_VALUES = {
    name: _xpath(f".//frame/@{name}") for name in ("action", "ped_crossing", "ped_sign", "stop_sign", "traffic_light")
}


def _frame_table(root: _Element, where: str, n_frames: int, attributes: Sequence[str]) -> list[list[str]]:
    """Values of ``attributes`` for frames 0..n_frames-1, in order; every frame exactly once."""
    table: list[list[str] | None] = [None] * n_frames
    for node in root.iter("frame"):
        fid = node.get("id")
        if fid is None:
            raise DataFormatError(f"{where}: <frame> is missing attribute 'id'")
        index = _int(fid, where, f'<frame id="{fid}">')
        if not 0 <= index < n_frames:
            raise DataFormatError(f'{where}: <frame id="{fid}"> is outside 0..{n_frames - 1}')
        if table[index] is not None:
            raise DataFormatError(f'{where}: <frame id="{fid}"> appears twice')
        row = []
        for name in attributes:
            value = node.get(name)
            if value is None:
                raise DataFormatError(f'{where}: <frame id="{fid}"> is missing attribute {name!r}')
            row.append(value)
        table[index] = row
    missing = [i for i, row in enumerate(table) if row is None]
    if missing:
        raise DataFormatError(f"{where}: no <frame> for {len(missing)} of {n_frames} frames (first id {missing[0]})")
    return table  # type: ignore[return-value]


def _codes(values: Sequence[str], mapping: dict[str, int], where: str, what: str) -> NDArray[np.int8]:
    out = _code_array(list(values), mapping, strip=False)
    bad = np.flatnonzero(out < 0)
    if bad.size:
        i = int(bad[0])
        raise DataFormatError(f'{where}: <frame id="{i}"> has {what}={values[i]!r}; expected one of {sorted(mapping)}')
    return out


def _frame_columns(root: _Element, where: str, n_frames: int, attributes: Sequence[str]) -> list[list[str]]:
    """Columns of ``attributes`` in frame order; the per-element table names any fault."""
    columns = [_FRAME_VALUES[name](root) for name in attributes]
    if int(_COUNT_FRAMES(root)) == n_frames and all(len(c) == n_frames for c in columns):
        ids = _FRAME_IDS(root)
        if len(ids) == n_frames and ids == list(map(str, range(n_frames))):
            return columns
    table = _frame_table(root, where, n_frames, attributes)
    return [[row[j] for row in table] for j in range(len(attributes))]


def read_vehicle(data: bytes, where: str, n_frames: int) -> NDArray[np.int8]:
    """:class:`VehicleAction` code per frame of an ``annotations_vehicle`` document."""
    root = parse(data, where)
    if root.tag != "vehicle_info":
        raise DataFormatError(f"{where}: root element is <{root.tag}>, expected <vehicle_info>")
    (actions,) = _frame_columns(root, where, n_frames, ("action",))
    return _codes(actions, ACTION_CODES, where, "action")


def read_traffic(
    data: bytes, where: str, n_frames: int
) -> tuple[str, tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.int8]]]:
    """Road type and per-frame (crossing, pedestrian sign, stop sign, light) of a traffic file."""
    root = parse(data, where)
    if root.tag != "traffic_scene":
        raise DataFormatError(f"{where}: root element is <{root.tag}>, expected <traffic_scene>")
    road = _text(root, "road_type", where, required=False)
    names = ("ped_crossing", "ped_sign", "stop_sign", "traffic_light")
    columns = _frame_columns(root, where, n_frames, names)
    crossing, sign, stop = (_codes(columns[j], {"0": 0, "1": 1}, where, names[j]).astype(bool) for j in range(3))
    light = _codes(columns[3], LIGHT_CODES, where, "traffic_light")
    return road, (crossing, sign, stop, light)
