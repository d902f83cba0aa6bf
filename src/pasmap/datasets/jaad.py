"""JAAD 2.0 annotations -> pasmap records (one adapter; reads the official layout only).

Reads ``annotations/``, ``annotations_vehicle/``, ``annotations_traffic/`` and ``split_ids/`` of the
public annotation repository (``ykotseruba/JAAD``), from the downloaded zip or an extracted folder,
into typed, array-backed records: per video the clip resolution, per frame the camera car's action
and the traffic context, and per box its label, track, occlusion and pixel corners.

Safety: every file is checked by expat with handlers that refuse any document type declaration,
entity declaration or external entity (the same guards as ``defusedxml``), so no entity is ever
expanded and nothing outside the file is read. Speed: files in the canonical layout that the official
tools write are then read with anchored regular expressions whose every match is counted against the
number of ``<box`` tags (any file that is not canonical is read by the general, slower tree path, which
gives the same records). A parsed dataset can be cached as ``.npz`` (never pickle) in the user cache
directory; the cache is keyed by the source's identity and invalidated when any source file changes.
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import NoReturn
from xml.etree import ElementTree as _StdET
from xml.parsers import expat

import numpy as np
from defusedxml import ElementTree as SafeET
from numpy.typing import NDArray

from pasmap.errors import DataFormatError

__all__ = [
    "BoxLabel",
    "JaadBoxes",
    "JaadDataset",
    "JaadVideo",
    "Occlusion",
    "TrafficLight",
    "VehicleAction",
    "default_cache_dir",
    "load_jaad",
]

#: Bumped whenever the records or the cache layout change (old caches are then ignored).
LOADER_VERSION = "jaad-1"


class VehicleAction(IntEnum):
    """The camera car's action per frame, in the row order of the paper's Table II."""

    MOVING_FAST = 0
    MOVING_SLOW = 1
    ACCELERATING = 2
    DECELERATING = 3
    STOPPED = 4


class BoxLabel(IntEnum):
    """Box label: ``pedestrian`` (with behaviour tags), ``ped`` (bystander), ``people`` (group)."""

    PEDESTRIAN = 0
    PED = 1
    PEOPLE = 2


class Occlusion(IntEnum):
    """Occlusion tag: none, part (> 25% hidden) or full (> 75% hidden)."""

    NONE = 0
    PART = 1
    FULL = 2


class TrafficLight(IntEnum):
    """State of a traffic light in view (``n/a`` when there is none)."""

    NONE = 0
    RED = 1
    GREEN = 2


_ACTION_CODES = {a.name.lower().encode(): a.value for a in VehicleAction}
_LABEL_CODES = {a.name.lower().encode(): a.value for a in BoxLabel}
_OCCLUSION_CODES = {a.name.lower().encode(): a.value for a in Occlusion}
_LIGHT_CODES = {b"n/a": 0, b"red": 1, b"green": 2}


@dataclass(frozen=True, eq=False)
class JaadBoxes:
    """Every bounding box of one video, as parallel arrays (one row per box).

    Boxes that CVAT marks ``outside="1"`` (the object has left the view) are not included; JAAD 2.0
    has none.

    Attributes
    ----------
    frame : ndarray of int32, shape (n,)
        Frame index of the box (0-based).
    track : ndarray of int32, shape (n,)
        Index into the video's ``track_ids`` / ``track_labels``.
    label : ndarray of int8, shape (n,)
        :class:`BoxLabel` code of the box's track.
    occlusion : ndarray of int8, shape (n,)
        :class:`Occlusion` code.
    occluded : ndarray of bool, shape (n,)
        The box's ``occluded`` flag (in JAAD 2.0 it equals part-or-full occlusion).
    ltrb_px : ndarray of float64, shape (n, 4)
        Corners ``(x_left, y_top, x_right, y_bottom)`` [px].
    """

    frame: NDArray[np.int32]
    track: NDArray[np.int32]
    label: NDArray[np.int8]
    occlusion: NDArray[np.int8]
    occluded: NDArray[np.bool_]
    ltrb_px: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = self.frame.shape[0]
        for name in ("track", "label", "occlusion", "occluded"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"JaadBoxes.{name} must have shape ({n},)")
        if self.ltrb_px.shape != (n, 4):
            raise ValueError(f"JaadBoxes.ltrb_px must have shape ({n}, 4)")

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    @property
    def height_px(self) -> NDArray[np.float64]:
        """Box heights [px], shape (n,)."""
        return self.ltrb_px[:, 3] - self.ltrb_px[:, 1]

    @property
    def centre_u_px(self) -> NDArray[np.float64]:
        """Box centre columns [px], shape (n,)."""
        return 0.5 * (self.ltrb_px[:, 0] + self.ltrb_px[:, 2])


@dataclass(frozen=True, eq=False)
class JaadVideo:
    """One JAAD clip: resolution, per-frame vehicle action and traffic context, and its boxes.

    Attributes
    ----------
    video_id : str
        For example ``"video_0001"``.
    width_px, height_px : int
        Clip resolution [px] (``meta/task/original_size``).
    n_frames : int
        Number of frames (``meta/task/size``).
    time_of_day, weather, location : str
        Video attributes (``meta/task/video_attributes``; empty when absent).
    road_type : str
        From the traffic file (``street``, ``parking_lot``, ``garage``).
    action : ndarray of int8, shape (n_frames,)
        :class:`VehicleAction` code of the camera car in each frame.
    ped_crossing, ped_sign, stop_sign : ndarray of bool, shape (n_frames,)
        Whether a pedestrian crossing, a pedestrian sign or a stop sign is in view.
    traffic_light : ndarray of int8, shape (n_frames,)
        :class:`TrafficLight` code of the light in view.
    track_ids : tuple of str
        Track ids (the ``id`` attribute of each track's first box, as the official interface reads it).
    track_labels : ndarray of int8, shape (n_tracks,)
        :class:`BoxLabel` code of each track.
    boxes : JaadBoxes
        All boxes of the clip.
    """

    video_id: str
    width_px: int
    height_px: int
    n_frames: int
    time_of_day: str
    weather: str
    location: str
    road_type: str
    action: NDArray[np.int8]
    ped_crossing: NDArray[np.bool_]
    ped_sign: NDArray[np.bool_]
    stop_sign: NDArray[np.bool_]
    traffic_light: NDArray[np.int8]
    track_ids: tuple[str, ...]
    track_labels: NDArray[np.int8]
    boxes: JaadBoxes

    def __post_init__(self) -> None:
        if self.width_px <= 0 or self.height_px <= 0:
            raise ValueError(f"{self.video_id}: resolution must be positive")
        for name in ("action", "ped_crossing", "ped_sign", "stop_sign", "traffic_light"):
            if getattr(self, name).shape != (self.n_frames,):
                raise ValueError(f"{self.video_id}: {name} must have shape ({self.n_frames},)")
        if self.track_labels.shape != (len(self.track_ids),):
            raise ValueError(f"{self.video_id}: one label per track expected")


@dataclass(frozen=True, eq=False)
class JaadDataset:
    """A set of JAAD videos plus the official split lists.

    Attributes
    ----------
    videos : tuple of JaadVideo
        Sorted by ``video_id``.
    splits : dict
        ``splits[kind][name]`` is the tuple of video ids listed in ``split_ids/<kind>/<name>.txt``
        (it may name videos that are not loaded; see :meth:`split`).
    source : str
        The path the data was read from.
    """

    videos: tuple[JaadVideo, ...]
    splits: dict[str, dict[str, tuple[str, ...]]] = field(default_factory=dict)
    source: str = ""

    def __len__(self) -> int:
        return len(self.videos)

    @property
    def video_ids(self) -> tuple[str, ...]:
        """Ids of the loaded videos."""
        return tuple(v.video_id for v in self.videos)

    def video(self, video_id: str) -> JaadVideo:
        """The video with this id; raises ``KeyError`` when it is not loaded."""
        for v in self.videos:
            if v.video_id == video_id:
                return v
        raise KeyError(video_id)

    def split(self, kind: str, name: str) -> tuple[str, ...]:
        """Ids of the loaded videos listed in ``split_ids/<kind>/<name>.txt``."""
        try:
            listed = self.splits[kind][name]
        except KeyError:
            raise KeyError(f"no split {kind}/{name} in {self.source}") from None
        present = set(self.video_ids)
        return tuple(v for v in listed if v in present)


# --------------------------------------------------------------------------------------------------
# Sources: a zip or a folder, with the annotation root found inside.


class _Source:
    """Read-only access to the files of an annotation tree (zip or folder)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._zip: zipfile.ZipFile | None = None
        if path.is_file():
            try:
                self._zip = zipfile.ZipFile(path)
            except (zipfile.BadZipFile, OSError) as error:
                raise DataFormatError(f"{path}: not a readable zip file ({error})") from None
            names = [n for n in self._zip.namelist() if not n.endswith("/")]
            self._infos = {i.filename: i for i in self._zip.infolist()}
        elif path.is_dir():
            names = []
            for sub in ("", "*/"):
                for kind in ("annotations", "annotations_vehicle", "annotations_traffic"):
                    names += [
                        p.relative_to(path).as_posix() for p in path.glob(f"{sub}{kind}/*.xml")
                    ]
                names += [
                    p.relative_to(path).as_posix() for p in path.glob(f"{sub}split_ids/*/*.txt")
                ]
        else:
            raise DataFormatError(
                f"{path}: no such file or folder (expected the JAAD zip or folder)"
            )
        roots = sorted(
            {n[: -len(m.group(0))] for n in names if (m := _ANNOTATION_NAME.search(n)) is not None}
        )
        if not roots:
            raise DataFormatError(
                f"{path}: no JAAD annotations found (expected annotations/video_NNNN.xml, as in the "
                "ykotseruba/JAAD repository)"
            )
        if len(roots) > 1:
            raise DataFormatError(f"{path}: several JAAD annotation trees found: {roots}")
        self.root = roots[0]
        self.names = {n[len(self.root) :] for n in names if n.startswith(self.root)}

    def close(self) -> None:
        if self._zip is not None:
            self._zip.close()

    def describe(self, relative: str) -> str:
        """A human-readable location of a file, for error messages."""
        if self._zip is not None:
            return f"{self.path}:{self.root}{relative}"
        return str(self.path / (self.root + relative))

    def read(self, relative: str) -> bytes:
        try:
            if self._zip is not None:
                return self._zip.read(self.root + relative)
            return (self.path / (self.root + relative)).read_bytes()
        except (OSError, KeyError, zipfile.BadZipFile, EOFError) as error:
            raise DataFormatError(f"{self.describe(relative)}: cannot read ({error})") from None

    def fingerprint(self, relatives: Iterable[str]) -> str:
        """A digest that changes whenever any of these files changes (CRC for zips, stat for folders)."""
        h = hashlib.sha256(LOADER_VERSION.encode())
        h.update(str(self.path.resolve()).encode())
        for rel in sorted(relatives):
            if self._zip is not None:
                info = self._infos[self.root + rel]
                h.update(f"{rel}\0{info.CRC}\0{info.file_size}\n".encode())
            else:
                st = (self.path / (self.root + rel)).stat()
                h.update(f"{rel}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
        return h.hexdigest()


_ANNOTATION_NAME = re.compile(r"annotations/video_\d+\.xml$")
_VIDEO_FILE = re.compile(r"annotations/video_\d+\.xml")


# --------------------------------------------------------------------------------------------------
# Safe XML.


def _check_safe_and_well_formed(data: bytes, where: str) -> None:
    """Run expat over the document; refuse DTDs, entity declarations and external entities."""
    parser = expat.ParserCreate()

    def refuse_dtd(name: str, *_: object) -> None:
        raise DataFormatError(
            f"{where}: refusing XML with a document type declaration <!DOCTYPE {name}> "
            "(entities are not allowed in JAAD annotations)"
        )

    def refuse_entity(name: str, *_: object) -> None:
        raise DataFormatError(f"{where}: refusing XML entity declaration <!ENTITY {name}>")

    def refuse_external(*_: object) -> NoReturn:
        raise DataFormatError(f"{where}: refusing an external entity reference")

    parser.StartDoctypeDeclHandler = refuse_dtd
    parser.EntityDeclHandler = refuse_entity
    parser.UnparsedEntityDeclHandler = refuse_entity
    parser.ExternalEntityRefHandler = refuse_external
    try:
        parser.Parse(data, True)
    except expat.ExpatError as error:
        offset = parser.ErrorByteIndex
        start = data.rfind(b"<", 0, max(offset, 0) + 1)
        tag = re.match(rb"</?([A-Za-z_][\w.-]*)", data[start:]) if start >= 0 else None
        near = f" near <{tag.group(1).decode()}>" if tag else ""
        raise DataFormatError(
            f"{where}: malformed XML{near}: {expat.errors.messages.get(error.code, error)} "
            f"(line {error.lineno}, column {error.offset})"
        ) from None


def _parse_tree(data: bytes, where: str, *, defused: bool = False):  # noqa: ANN202 - an Element
    """Element tree of a document with no DTD (checked by the caller).

    With no document type declaration there is no entity to expand and no external entity to
    fetch, so the C parser of the standard library is safe here; ``defused=True`` adds
    ``defusedxml``'s own guards (slower, pure-Python tree builder).
    """
    try:
        if defused:
            return SafeET.fromstring(
                data, forbid_dtd=True, forbid_entities=True, forbid_external=True
            )
        return _StdET.fromstring(data)
    except Exception as error:  # a broken header in the fast path; expat names the rest
        raise DataFormatError(f"{where}: cannot parse XML ({error})") from None


def _is_plain(data: bytes) -> bool:
    """True for UTF-8 documents with no comments, CDATA, processing instructions or references."""
    start = len(data) - len(data.lstrip())
    if data[start : start + 1] != b"<":
        return False
    if data.startswith(b"<?xml", start):
        end = data.find(b"?>", start)
        decl = data[start : end + 2].lower()
        if b"encoding" in decl and not re.search(rb"encoding=[\"'](utf-8|us-ascii)[\"']", decl):
            return False
        start = end + 2
    # three memchr-speed scans beat one regex alternation by an order of magnitude
    return data.find(b"<!", start) < 0 and data.find(b"<?", start) < 0 and data.find(b"&") < 0


# --------------------------------------------------------------------------------------------------
# Annotation file (boxes).

_FIELDS = ("frame", "keyframe", "occluded", "outside", "xbr", "xtl", "ybr", "ytl")
_ATTR = rb'<attribute name="(?!occlusion")[a-z_]+">[^<]*</attribute>'
_BOX_FAST = re.compile(
    rb"(<box ([^>]*)>(?:"
    + _ATTR
    + rb')*<attribute name="occlusion">([a-z]*)</attribute>(?:'
    + _ATTR
    + rb")*</box>)"
)
_TRACK_HEAD = re.compile(rb'label="([^"]*)">')
_ID_FAST = re.compile(rb'<attribute name="id">([^<]*)</attribute>')
_BOX_SKELETON = b" ".join(f'{name}=""'.encode() for name in _FIELDS)
_NUMBER_CHARS = b"0123456789.-+"
_TO_SPACES = bytes(c if c in _NUMBER_CHARS else 32 for c in range(256))


@dataclass
class _Meta:
    video_id: str
    width_px: int
    height_px: int
    n_frames: int
    time_of_day: str
    weather: str
    location: str


def _text(root, path: str, where: str, *, required: bool = True) -> str:  # noqa: ANN001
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


def _parse_meta(root, where: str) -> _Meta:  # noqa: ANN001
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
    return _Meta(
        video_id=_text(root, task + "name", where),
        width_px=width,
        height_px=height,
        n_frames=n_frames,
        time_of_day=_text(root, attrs + "time_of_day", where, required=False),
        weather=_text(root, attrs + "weather", where, required=False),
        location=_text(root, attrs + "location", where, required=False),
    )


@dataclass
class _BoxColumns:
    track_ids: list[str]
    track_labels: list[int]
    frame: NDArray[np.int32]
    track: NDArray[np.int32]
    occlusion: NDArray[np.int8]
    occluded: NDArray[np.bool_]
    outside: NDArray[np.bool_]
    ltrb_px: NDArray[np.float64]


def _read_fast(data: bytes, where: str) -> tuple[_Meta, _BoxColumns] | None:
    """Read a canonical annotation file; ``None`` when it is not canonical.

    Only called on plain documents (no ``<!``, ``<?`` or ``&``, so no DTD and no entity), this is
    also the well-formedness check: the header is parsed as XML, and in every track the strict box
    pattern's matches, which are disjoint, must add up to the track's whole length, so they tile it.
    """
    segments = data.split(b"<track ")
    try:
        header = segments[0] + (b"</annotations>" if len(segments) > 1 else b"")
        meta = _parse_meta(_parse_tree(header, where), where)
    except DataFormatError:
        return None
    labels: list[int] = []
    ids: list[str] = []
    counts: list[int] = []
    tags: list[bytes] = []
    occ: list[bytes] = []
    last = len(segments) - 1
    for index, segment in enumerate(segments[1:], start=1):
        head = _TRACK_HEAD.match(segment)
        if head is None or head.group(1) not in _LABEL_CODES:
            return None
        tail = b"</track></annotations>" if index == last else b"</track>"
        end = len(segment.rstrip()) if index == last else len(segment)
        if not segment.startswith(tail, end - len(tail)):
            return None
        found = _BOX_FAST.findall(segment, head.end(), end - len(tail))
        if not found or sum(len(f[0]) for f in found) != end - len(tail) - head.end():
            return None
        first_id = _ID_FAST.search(found[0][0])
        if first_id is None:
            return None
        try:
            ids.append(first_id.group(1).decode("utf-8").strip())
        except UnicodeDecodeError:
            return None
        labels.append(_LABEL_CODES[head.group(1)])
        counts.append(len(found))
        tags += [f[1] for f in found]
        occ += [f[2] for f in found]
    n = len(tags)
    if n == 0:
        return meta, _BoxColumns(ids, labels, *_empty_columns())
    joined = b" ".join(tags)
    if joined.translate(None, _NUMBER_CHARS) != b" ".join([_BOX_SKELETON] * n):
        return None
    try:
        values = np.array(joined.translate(_TO_SPACES).split(), dtype=np.float64).reshape(n, 8)
    except ValueError:
        return None
    occ_array = np.array(occ)
    occlusion = np.full(n, -1, dtype=np.int8)
    for name, code in _OCCLUSION_CODES.items():
        occlusion[occ_array == name] = code
    if (occlusion < 0).any():
        return None  # the general path names the element and value
    flags = values[:, 1:4]
    if not np.all((flags == 0) | (flags == 1)) or not np.all(
        values[:, 0] == np.round(values[:, 0])
    ):
        return None
    return meta, _BoxColumns(
        track_ids=ids,
        track_labels=labels,
        frame=values[:, 0].astype(np.int32),
        track=np.repeat(np.arange(len(counts), dtype=np.int32), counts),
        occlusion=occlusion,
        occluded=values[:, 2] == 1,
        outside=values[:, 3] == 1,
        ltrb_px=values[:, [5, 7, 4, 6]],
    )


def _empty_columns() -> tuple:
    return (
        np.zeros(0, np.int32),
        np.zeros(0, np.int32),
        np.zeros(0, np.int8),
        np.zeros(0, bool),
        np.zeros(0, bool),
        np.zeros((0, 4)),
    )


def _boxes_general(root, where: str) -> _BoxColumns:  # noqa: ANN001
    """Read boxes from an element tree, naming the element at fault on any error."""
    ids: list[str] = []
    labels: list[int] = []
    rows: list[tuple[float, ...]] = []
    occ: list[int] = []
    track_of: list[int] = []
    for t_index, track in enumerate(root.findall("track")):
        label = track.get("label")
        if label is None or label.encode() not in _LABEL_CODES:
            raise DataFormatError(
                f"{where}: <track> #{t_index} has label {label!r}; expected one of "
                f"{sorted(k.decode() for k in _LABEL_CODES)}"
            )
        boxes = track.findall("box")
        if not boxes:
            raise DataFormatError(f"{where}: <track label={label!r}> #{t_index} has no <box>")
        id_node = boxes[0].find("attribute[@name='id']")
        if id_node is None or not (id_node.text or "").strip():
            raise DataFormatError(
                f"{where}: first <box> of <track label={label!r}> #{t_index} has no "
                '<attribute name="id">'
            )
        ids.append(id_node.text.strip())
        labels.append(_LABEL_CODES[label.encode()])
        for b_index, box in enumerate(boxes):
            element = f"<box> #{b_index} (frame={box.get('frame')!r}) of track {ids[-1]!r}"
            row = []
            for name in _FIELDS:
                text = box.get(name)
                if text is None:
                    raise DataFormatError(f"{where}: {element} is missing attribute {name!r}")
                try:
                    row.append(float(text))
                except ValueError:
                    raise DataFormatError(
                        f"{where}: {element} attribute {name!r} is not a number: {text!r}"
                    ) from None
            if row[0] != int(row[0]) or not all(v in (0.0, 1.0) for v in row[1:4]):
                raise DataFormatError(
                    f"{where}: {element}: frame must be an integer and keyframe/occluded/outside 0 or 1"
                )
            node = box.find("attribute[@name='occlusion']")
            value = (node.text or "").strip() if node is not None else None
            if value is None or value.encode() not in _OCCLUSION_CODES:
                raise DataFormatError(
                    f'{where}: {element} has <attribute name="occlusion"> {value!r}; expected '
                    "none, part or full"
                )
            rows.append(tuple(row))
            occ.append(_OCCLUSION_CODES[value.encode()])
            track_of.append(t_index)
    if not rows:
        return _BoxColumns(ids, labels, *_empty_columns())
    values = np.array(rows, dtype=np.float64)
    return _BoxColumns(
        track_ids=ids,
        track_labels=labels,
        frame=values[:, 0].astype(np.int32),
        track=np.array(track_of, dtype=np.int32),
        occlusion=np.array(occ, dtype=np.int8),
        occluded=values[:, 2] == 1,
        outside=values[:, 3] == 1,
        ltrb_px=values[:, [5, 7, 4, 6]],
    )


def _validate_boxes(columns: _BoxColumns, meta: _Meta, where: str) -> None:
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


def _read_annotation(data: bytes, where: str, *, fast: bool = True) -> tuple[_Meta, _BoxColumns]:
    result = _read_fast(data, where) if fast and _is_plain(data) else None
    if result is not None:
        meta, columns = result
    else:
        _check_safe_and_well_formed(data, where)
        root = _parse_tree(data, where, defused=True)
        meta = _parse_meta(root, where)
        columns = _boxes_general(root, where)
    _validate_boxes(columns, meta, where)
    return meta, columns


# --------------------------------------------------------------------------------------------------
# Vehicle and traffic files.


def _frame_table(root, where: str, n_frames: int, attributes: Sequence[str]) -> list[list[str]]:  # noqa: ANN001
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
        raise DataFormatError(
            f"{where}: no <frame> for {len(missing)} of {n_frames} frames (first id {missing[0]})"
        )
    return table  # type: ignore[return-value]


def _codes(
    values: Sequence[str], mapping: dict[bytes, int], where: str, what: str
) -> NDArray[np.int8]:
    out = np.empty(len(values), dtype=np.int8)
    for i, value in enumerate(values):
        code = mapping.get(value.encode())
        if code is None:
            raise DataFormatError(
                f'{where}: <frame id="{i}"> has {what}={value!r}; expected one of '
                f"{sorted(k.decode() for k in mapping)}"
            )
        out[i] = code
    return out


_VEHICLE_FAST = re.compile(rb'<frame action="([a-z_]*)" id="(\d+)" ?/>')
_VEHICLE_WHOLE = re.compile(
    rb'\s*<vehicle_info>(?:<frame action="[a-z_]*" id="\d+" ?/>)*</vehicle_info>\s*'
)
_TRAFFIC_WHOLE = re.compile(
    rb"\s*<traffic_scene><road_type>[a-z_]*</road_type>(?:<frame id=\"\d+\" ped_crossing=\"[01]\" "
    rb'ped_sign="[01]" stop_sign="[01]" traffic_light="[a-z/]*" ?/>)*</traffic_scene>\s*'
)
_TRAFFIC_FAST = re.compile(
    rb'<frame id="(\d+)" ped_crossing="([01])" ped_sign="([01])" stop_sign="([01])" '
    rb'traffic_light="([a-z/]*)" ?/>'
)


def _fast_frames(
    data: bytes, whole: re.Pattern[bytes], pattern: re.Pattern[bytes], n_frames: int, id_group: int
) -> list | None:
    """Rows of a canonical per-frame file, or ``None`` (then the tree path reads it).

    ``whole`` must match the entire plain document: that is its well-formedness check.
    """
    if not _is_plain(data) or whole.fullmatch(data) is None:
        return None
    rows = pattern.findall(data)
    if len(rows) != data.count(b"<frame") or len(rows) != n_frames:
        return None
    if [int(r[id_group]) for r in rows] != list(range(n_frames)):
        return None
    return rows


def _fast_codes(values: list[bytes], mapping: dict[bytes, int]) -> NDArray[np.int8] | None:
    array = np.array(values) if values else np.zeros(0, dtype="S1")
    out = np.full(len(values), -1, dtype=np.int8)
    for name, code in mapping.items():
        out[array == name] = code
    return None if (out < 0).any() else out


def _read_vehicle(data: bytes, where: str, n_frames: int, *, fast: bool = True) -> NDArray[np.int8]:
    rows = _fast_frames(data, _VEHICLE_WHOLE, _VEHICLE_FAST, n_frames, 1) if fast else None
    if rows is not None:
        codes = _fast_codes([r[0] for r in rows], _ACTION_CODES)
        if codes is not None:
            return codes
    _check_safe_and_well_formed(data, where)
    root = _parse_tree(data, where)
    if root.tag != "vehicle_info":
        raise DataFormatError(f"{where}: root element is <{root.tag}>, expected <vehicle_info>")
    table = _frame_table(root, where, n_frames, ("action",))
    return _codes([row[0] for row in table], _ACTION_CODES, where, "action")


def _read_traffic(
    data: bytes, where: str, n_frames: int, *, fast: bool = True
) -> tuple[str, tuple[NDArray, ...]]:
    rows = _fast_frames(data, _TRAFFIC_WHOLE, _TRAFFIC_FAST, n_frames, 0) if fast else None
    road = re.match(rb"\s*<traffic_scene><road_type>([a-z_]*)</road_type>", data)
    if rows is not None and road is not None:
        light = _fast_codes([r[4] for r in rows], _LIGHT_CODES)
        if light is not None:
            flags = np.array([r[1:4] for r in rows], dtype="S1").reshape(n_frames, 3) == b"1"
            return road.group(1).decode(), (flags[:, 0], flags[:, 1], flags[:, 2], light)
    _check_safe_and_well_formed(data, where)
    root = _parse_tree(data, where)
    if root.tag != "traffic_scene":
        raise DataFormatError(f"{where}: root element is <{root.tag}>, expected <traffic_scene>")
    road_text = _text(root, "road_type", where, required=False)
    names = ("ped_crossing", "ped_sign", "stop_sign", "traffic_light")
    table = _frame_table(root, where, n_frames, names)
    flag_arrays = []
    for column, name in enumerate(names[:3]):
        values = [row[column] for row in table]
        flag_arrays.append(_codes(values, {b"0": 0, b"1": 1}, where, name).astype(bool))
    light = _codes([row[3] for row in table], _LIGHT_CODES, where, "traffic_light")
    return road_text, (*flag_arrays, light)


# --------------------------------------------------------------------------------------------------
# Loading.


def _video_files(video_id: str) -> tuple[str, str, str]:
    return (
        f"annotations/{video_id}.xml",
        f"annotations_vehicle/{video_id}_vehicle.xml",
        f"annotations_traffic/{video_id}_traffic.xml",
    )


def _load_video(source: _Source, video_id: str, *, fast: bool) -> JaadVideo:
    ann, veh, tra = _video_files(video_id)
    for rel in (veh, tra):
        if rel not in source.names:
            raise DataFormatError(f"{source.describe(rel)}: missing (needed for {video_id})")
    where = source.describe(ann)
    meta, columns = _read_annotation(source.read(ann), where, fast=fast)
    if meta.video_id != video_id:
        raise DataFormatError(f"{where}: <name> is {meta.video_id!r}, expected {video_id!r}")
    action = _read_vehicle(source.read(veh), source.describe(veh), meta.n_frames, fast=fast)
    road, (crossing, sign, stop, light) = _read_traffic(
        source.read(tra), source.describe(tra), meta.n_frames, fast=fast
    )
    keep = ~columns.outside  # CVAT marks boxes of objects that left the view as outside
    boxes = JaadBoxes(
        frame=columns.frame[keep],
        track=columns.track[keep],
        label=np.asarray(columns.track_labels, dtype=np.int8)[columns.track[keep]],
        occlusion=columns.occlusion[keep],
        occluded=columns.occluded[keep],
        ltrb_px=columns.ltrb_px[keep],
    )
    return JaadVideo(
        video_id=video_id,
        width_px=meta.width_px,
        height_px=meta.height_px,
        n_frames=meta.n_frames,
        time_of_day=meta.time_of_day,
        weather=meta.weather,
        location=meta.location,
        road_type=road,
        action=action,
        ped_crossing=crossing,
        ped_sign=sign,
        stop_sign=stop,
        traffic_light=light,
        track_ids=tuple(columns.track_ids),
        track_labels=np.asarray(columns.track_labels, dtype=np.int8),
        boxes=boxes,
    )


def _read_splits(source: _Source) -> dict[str, dict[str, tuple[str, ...]]]:
    splits: dict[str, dict[str, tuple[str, ...]]] = {}
    for rel in sorted(n for n in source.names if n.startswith("split_ids/") and n.endswith(".txt")):
        parts = rel.split("/")
        if len(parts) != 3:
            continue
        text = source.read(rel).decode("utf-8", errors="replace")
        ids = tuple(line.strip() for line in text.splitlines() if line.strip())
        splits.setdefault(parts[1], {})[parts[2][:-4]] = ids
    return splits


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/pasmap`` or ``~/.cache/pasmap``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pasmap"


def load_jaad(
    path: str | os.PathLike[str],
    *,
    videos: Iterable[str] | None = None,
    cache: bool = False,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: bool = False,
    fast: bool = True,
) -> JaadDataset:
    """Load JAAD annotations from the official zip or an extracted folder.

    Parameters
    ----------
    path : path-like
        The annotation repository's zip (as GitHub serves it, top folder ``JAAD-master/``) or a
        folder holding ``annotations/`` (directly or one level down).
    videos : iterable of str, optional
        Video ids to load (default: every ``annotations/video_NNNN.xml`` present). Ids that split
        files list but that are absent are never an error; ids asked for here that are absent are.
    cache : bool, default False
        Keep a parsed copy as ``.npz`` in ``cache_dir`` and reuse it while no source file changes.
    cache_dir : path-like, optional
        Where caches go (default :func:`default_cache_dir`). Never beside the data.
    progress : bool, default False
        Show a tqdm progress bar on stderr.
    fast : bool, default True
        Use the validated fast path for canonical files (``False`` forces the general tree path;
        both give identical records).

    Returns
    -------
    JaadDataset

    Raises
    ------
    DataFormatError
        When the path holds no JAAD annotations, or a file is malformed, hostile (DTD, entities),
        truncated or inconsistent; the message names the file and the element.
    """
    source = _Source(Path(path))
    try:
        present = sorted(
            n[len("annotations/") : -len(".xml")] for n in source.names if _VIDEO_FILE.fullmatch(n)
        )
        if videos is None:
            wanted = present
        else:
            wanted = sorted(set(videos))
            missing = sorted(set(wanted) - set(present))
            if missing:
                raise DataFormatError(
                    f"{path}: videos not found under annotations/: {', '.join(missing[:5])}"
                    + (" ..." if len(missing) > 5 else "")
                )
        files = [f for v in wanted for f in _video_files(v) if f in source.names]
        files += [n for n in source.names if n.startswith("split_ids/")]
        cache_file = None
        fingerprint = ""
        if cache:
            fingerprint = source.fingerprint(files)
            key = hashlib.sha256(
                f"{Path(path).resolve()}\0{','.join(wanted)}\0{LOADER_VERSION}".encode()
            ).hexdigest()[:24]
            cache_file = Path(cache_dir or default_cache_dir()) / f"jaad-{key}.npz"
            cached = _read_cache(cache_file, fingerprint, str(path))
            if cached is not None:
                return cached
        iterator: Iterable[str] = wanted
        if progress:
            from tqdm import tqdm

            iterator = tqdm(wanted, desc="JAAD videos", unit="video", leave=False)
        loaded = tuple(_load_video(source, v, fast=fast) for v in iterator)
        dataset = JaadDataset(videos=loaded, splits=_read_splits(source), source=str(path))
        if cache_file is not None:
            _write_cache(cache_file, dataset, fingerprint)
        return dataset
    finally:
        source.close()


# --------------------------------------------------------------------------------------------------
# Cache (.npz, no pickle).

_VIDEO_STR = ("video_id", "time_of_day", "weather", "location", "road_type")
_VIDEO_INT = ("width_px", "height_px", "n_frames")
_FRAME_ARRAYS = ("action", "ped_crossing", "ped_sign", "stop_sign", "traffic_light")
_BOX_ARRAYS = ("frame", "track", "label", "occlusion", "occluded", "ltrb_px")


def _write_cache(cache_file: Path, dataset: JaadDataset, fingerprint: str) -> None:
    v = dataset.videos
    arrays: dict[str, np.ndarray] = {
        "fingerprint": np.array(fingerprint),
        "version": np.array(LOADER_VERSION),
    }
    for name in _VIDEO_STR:
        arrays[f"video_{name}"] = np.array([getattr(x, name) for x in v], dtype=str)
    for name in _VIDEO_INT:
        arrays[f"video_{name}"] = np.array([getattr(x, name) for x in v], dtype=np.int64)
    for name in _FRAME_ARRAYS:
        arrays[f"frame_{name}"] = (
            np.concatenate([getattr(x, name) for x in v]) if v else np.zeros(0)
        )
    for name in _BOX_ARRAYS:
        arrays[f"box_{name}"] = (
            np.concatenate([getattr(x.boxes, name) for x in v]) if v else np.zeros(0)
        )
    arrays["video_n_boxes"] = np.array([len(x.boxes) for x in v], dtype=np.int64)
    arrays["video_n_tracks"] = np.array([len(x.track_ids) for x in v], dtype=np.int64)
    arrays["track_ids"] = np.array([t for x in v for t in x.track_ids], dtype=str)
    arrays["track_labels"] = (
        np.concatenate([x.track_labels for x in v]) if v else np.zeros(0, np.int8)
    )
    split_keys = []
    for kind, names in dataset.splits.items():
        for name, ids in names.items():
            split_keys.append(f"{kind}/{name}")
            arrays[f"split_{len(split_keys) - 1}"] = np.array(ids, dtype=str)
    arrays["split_keys"] = np.array(split_keys, dtype=str)
    try:
        cache_file.parent.mkdir(parents=True, exist_ok=True)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]  # stub: **kwds vs allow_pickle
        tmp = cache_file.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(buffer.getvalue())
        os.replace(tmp, cache_file)
    except OSError:
        pass  # a cache that cannot be written is only a lost speed-up


def _read_cache(cache_file: Path, fingerprint: str, source: str) -> JaadDataset | None:
    if not cache_file.is_file():
        return None
    try:
        with np.load(cache_file, allow_pickle=False) as z:
            if str(z["version"]) != LOADER_VERSION or str(z["fingerprint"]) != fingerprint:
                return None
            a = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError):
        return None  # a damaged cache is rebuilt, never trusted
    n_frames = a["video_n_frames"]
    f_off = np.concatenate([[0], np.cumsum(n_frames)])
    b_off = np.concatenate([[0], np.cumsum(a["video_n_boxes"])])
    t_off = np.concatenate([[0], np.cumsum(a["video_n_tracks"])])
    videos = []
    for i in range(len(n_frames)):
        fs, bs, ts = (
            slice(f_off[i], f_off[i + 1]),
            slice(b_off[i], b_off[i + 1]),
            slice(t_off[i], t_off[i + 1]),
        )
        boxes = JaadBoxes(**{name: a[f"box_{name}"][bs] for name in _BOX_ARRAYS})
        videos.append(
            JaadVideo(
                **{name: str(a[f"video_{name}"][i]) for name in _VIDEO_STR},  # type: ignore[arg-type]  # mypy matches **dict to every field
                **{name: int(a[f"video_{name}"][i]) for name in _VIDEO_INT},  # type: ignore[arg-type]  # mypy matches **dict to every field
                **{name: a[f"frame_{name}"][fs] for name in _FRAME_ARRAYS},
                track_ids=tuple(str(t) for t in a["track_ids"][ts]),
                track_labels=a["track_labels"][ts],
                boxes=boxes,
            )
        )
    splits: dict[str, dict[str, tuple[str, ...]]] = {}
    for j, key in enumerate(a["split_keys"]):
        kind, name = str(key).split("/", 1)
        splits.setdefault(kind, {})[name] = tuple(str(s) for s in a[f"split_{j}"])
    return JaadDataset(videos=tuple(videos), splits=splits, source=source)
