"""DUT top-view trajectories (Yang et al., IEEE IV 2019): raw files -> typed clip records.

Reads the upstream layout (``data/trajectories_filtered/*_traj_{ped,veh}_filtered.csv``,
``data/ratios/*_ratio_pixel2meter.txt``, ``crop_offsets.csv``) from the zip or from an extracted
folder, validates every file and row, and converts all positions into one common frame shared by
the clips of a location (clip metres plus the crop offset divided by the clip's pixels-per-metre).

The data frame is the image frame: x to the right, y *down* the top-view image, headings measured
from +x towards +y. Seen from above it is therefore a mirror image of the ground; all geometry in
pasmap is consistent within it, and only "left"/"right" of a driver swap (see
:data:`REAL_LEFT_SIGN`). Upstream has no licence file: read the data in place, never copy it.
"""

from __future__ import annotations

import csv
import io
import re
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pasmap.datasets.crosswalk import CrosswalkEstimate, CrosswalkInferenceConfig, infer_crosswalk
from pasmap.errors import DataFormatError
from pasmap.trajectory import AgentKind

__all__ = [
    "DUT_FPS",
    "KNOWN_MISSING_PEDESTRIAN_FILES",
    "REAL_LEFT_SIGN",
    "DutClip",
    "DutSource",
    "DutTrack",
    "infer_dut_crosswalk",
    "load_dut",
    "session_of",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DUT_FPS = 23.98
"""Frame rate of every DUT clip [frames/s] (upstream README)."""

KNOWN_MISSING_PEDESTRIAN_FILES = frozenset({"roundabout_03", "roundabout_05"})
"""Clips whose pedestrian file is missing upstream; they load with no pedestrians."""

REAL_LEFT_SIGN = -1.0
"""Sign of body-frame y that points to a driver's real left in the (y-down, mirrored) data frame."""

PARKED_MAX_SPEED_MPS = 0.3
"""A vehicle whose speed never exceeds this is parked [m/s] (parked cars peak at 0.08 m/s)."""

_TRAJ_DIR = "data/trajectories_filtered"
_RATIO_DIR = "data/ratios"
_BACKGROUND_DIR = "data/backgrounds"
_OFFSETS = "crop_offsets.csv"
_PED_COLUMNS = ("id", "frame", "x_est", "y_est", "vx_est", "vy_est")
_VEH_COLUMNS = ("id", "frame", "x_est", "y_est", "psi_est", "vel_est")
_OFFSET_COLUMNS = ("clip", "x0_px", "y0_px", "width_px", "height_px")
_CLIP_RE = re.compile(r"^(intersection|roundabout)_\d+$")


@dataclass(frozen=True)
class DutTrack:
    """One agent of a clip, in the clip's common frame.

    Attributes
    ----------
    track_id : int
        Upstream id, unique per clip and kind.
    kind : AgentKind
        Vehicle or pedestrian.
    frame : ndarray of shape (n,), int
        Video frame numbers (1-based), strictly increasing.
    xy_m : ndarray of shape (n, 2)
        Position in the common frame [m].
    heading_rad : ndarray of shape (n,)
        Heading [rad]: the EKF heading for vehicles, the velocity direction for pedestrians.
    speed_mps : ndarray of shape (n,)
        Speed [m/s].
    """

    track_id: int
    kind: AgentKind
    frame: IntArray
    xy_m: FloatArray
    heading_rad: FloatArray
    speed_mps: FloatArray

    def __post_init__(self) -> None:
        n = self.frame.shape[0]
        if self.frame.ndim != 1 or n < 1 or np.any(np.diff(self.frame) <= 0):
            raise ValueError(f"track {self.track_id}: frames must be strictly increasing, length >= 1")
        if self.xy_m.shape != (n, 2) or self.heading_rad.shape != (n,) or self.speed_mps.shape != (n,):
            raise ValueError(f"track {self.track_id}: array shapes do not match {n} frames")

    @property
    def is_parked(self) -> bool:
        """Whether the vehicle never moves faster than :data:`PARKED_MAX_SPEED_MPS`."""
        return bool(np.max(np.abs(self.speed_mps)) <= PARKED_MAX_SPEED_MPS)


@dataclass(frozen=True)
class DutClip:
    """One DUT clip: calibration, crop and the tracks in the common frame.

    Attributes
    ----------
    name : str
        Clip name, e.g. ``"intersection_02"``.
    fps : float
        Frame rate [frames/s].
    pixels_per_m : float
        The clip's ratio (1920x1080 video pixels per metre).
    crop_offset_px : tuple of float
        Top-left corner (x0, y0) of the clip's crop in the stabilised video [px].
    crop_size_px : tuple of float
        Width and height of the crop [px].
    vehicles, pedestrians : tuple of DutTrack
        Tracks, positions already in the common frame.
    has_pedestrian_file : bool
        False for the clips in :data:`KNOWN_MISSING_PEDESTRIAN_FILES`.
    """

    name: str
    fps: float
    pixels_per_m: float
    crop_offset_px: tuple[float, float]
    crop_size_px: tuple[float, float]
    vehicles: tuple[DutTrack, ...]
    pedestrians: tuple[DutTrack, ...]
    has_pedestrian_file: bool = True

    def __post_init__(self) -> None:
        if not (self.fps > 0 and self.pixels_per_m > 0):
            raise ValueError(f"clip {self.name}: fps and pixels_per_m must be positive")

    @property
    def scene(self) -> str:
        """``"intersection"`` (the crosswalk) or ``"roundabout"`` (the shared space)."""
        return self.name.split("_")[0]

    @property
    def offset_m(self) -> tuple[float, float]:
        """What was added to the clip's metres to reach the common frame [m]."""
        return (self.crop_offset_px[0] / self.pixels_per_m, self.crop_offset_px[1] / self.pixels_per_m)

    def crop_bounds_m(self, margin_m: float = 0.0) -> tuple[float, float, float, float]:
        """The tracked area (the crop) in the common frame, shrunk by ``margin_m``.

        Returns
        -------
        tuple of float
            ``(x_min, y_min, x_max, y_max)`` [m].
        """
        x0, y0 = self.offset_m
        w = self.crop_size_px[0] / self.pixels_per_m
        h = self.crop_size_px[1] / self.pixels_per_m
        return (x0 + margin_m, y0 + margin_m, x0 + w - margin_m, y0 + h - margin_m)

    def time_s(self, frame: IntArray) -> FloatArray:
        """Time stamps [s] of video frames (frame 1 is t = 0)."""
        return (np.asarray(frame, dtype=float) - 1.0) / self.fps

    @property
    def frame_range(self) -> tuple[int, int]:
        """First and last frame with any track."""
        frames = [t.frame for t in (*self.vehicles, *self.pedestrians)]
        if not frames:
            return (1, 1)
        return (int(min(f[0] for f in frames)), int(max(f[-1] for f in frames)))


def session_of(clip: DutClip) -> str:
    """Recording-session key of a clip, inferred from the data.

    Clips that show parked vehicles (in DUT: the same two cars in intersection_02..10, lining up to
    about 0.5 m in the common frame) are taken to be one session, ``"<scene>_parked"``; every other
    clip is its own session. Used for session-grouped splits.
    """
    if any(v.is_parked for v in clip.vehicles):
        return f"{clip.scene}_parked"
    return clip.name


class DutSource:
    """Read access to the DUT files in a zip or an extracted folder.

    Parameters
    ----------
    path : str or Path
        ``DUT.zip``, the extracted ``vci-dataset-dut-master`` folder, or a folder containing it.

    Raises
    ------
    DataFormatError
        If ``path`` does not exist or holds no DUT layout.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise DataFormatError(f"{self.path}: no such file or folder (expected DUT.zip or its folder)")
        self._zip: zipfile.ZipFile | None = None
        if self.path.is_file():
            try:
                self._zip = zipfile.ZipFile(self.path)
            except zipfile.BadZipFile as error:
                raise DataFormatError(f"{self.path}: not a zip file ({error})") from error
            names = self._zip.namelist()
        else:
            names = [p.relative_to(self.path).as_posix() for p in self.path.rglob("*") if p.is_file()]
        self._names = set(names)
        self.prefix = self._find_prefix(names)

    def _find_prefix(self, names: Iterable[str]) -> str:
        marker = f"{_TRAJ_DIR}/"
        prefixes = sorted({n[: n.index(marker)] for n in names if marker in n}, key=len)
        if not prefixes:
            raise DataFormatError(f"{self.path}: no '{_TRAJ_DIR}/' inside; is this the DUT dataset (DUT.zip)?")
        return prefixes[0]

    def close(self) -> None:
        """Close the zip, if one is open."""
        if self._zip is not None:
            self._zip.close()

    def __enter__(self) -> DutSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self, member: str) -> str:
        """A human-readable location of ``member`` for error messages."""
        return f"{self.path}:{self.prefix}{member}" if self._zip else str(self.path / self.prefix / member)

    def exists(self, member: str) -> bool:
        """Whether ``member`` (relative to the dataset root) exists."""
        return f"{self.prefix}{member}" in self._names

    def read_bytes(self, member: str) -> bytes:
        """Contents of ``member``; raises :class:`DataFormatError` naming it when missing."""
        if not self.exists(member):
            raise DataFormatError(f"{self.describe(member)}: file is missing")
        if self._zip is not None:
            return self._zip.read(f"{self.prefix}{member}")
        return (self.path / f"{self.prefix}{member}").read_bytes()

    def read_text(self, member: str) -> str:
        """Contents of ``member`` as UTF-8 text."""
        data = self.read_bytes(member)
        try:
            return data.decode("utf-8-sig")
        except UnicodeDecodeError as error:
            raise DataFormatError(f"{self.describe(member)}: not UTF-8 text ({error})") from error

    def clip_names(self) -> list[str]:
        """Clips that have a vehicle trajectory file, sorted."""
        suffix = "_traj_veh_filtered.csv"
        head = f"{self.prefix}{_TRAJ_DIR}/"
        names = [n[len(head) : -len(suffix)] for n in self._names if n.startswith(head) and n.endswith(suffix)]
        return sorted(n for n in names if _CLIP_RE.match(n))

    def background_member(self, clip: str) -> str:
        """Path (relative to the dataset root) of a clip's background image."""
        return f"{_BACKGROUND_DIR}/{clip}_background_GSOC.png"


def _parse_table(
    text: str, where: str, columns: Sequence[str], int_columns: Sequence[str] = ()
) -> dict[str, np.ndarray]:
    """Parse a CSV with a header into float columns, naming file and row on any problem."""
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise DataFormatError(f"{where}: empty file (expected a header row)") from None
    missing = [c for c in columns if c not in header]
    if missing:
        raise DataFormatError(f"{where}: missing column(s) {', '.join(missing)} in header {header}")
    index = [header.index(c) for c in columns]
    rows: list[list[float]] = []
    for row_number, row in enumerate(reader, start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise DataFormatError(f"{where}: row {row_number} has {len(row)} fields, header has {len(header)}")
        values = []
        for name, i in zip(columns, index, strict=True):
            cell = row[i].strip()
            try:
                value = float(cell)
            except ValueError:
                raise DataFormatError(f"{where}: row {row_number}, column '{name}': {cell!r} is not a number") from None
            if not np.isfinite(value):
                raise DataFormatError(f"{where}: row {row_number}, column '{name}': {cell!r} is not finite")
            if name in int_columns and value != int(value):
                raise DataFormatError(f"{where}: row {row_number}, column '{name}': {cell!r} is not an integer")
            values.append(value)
        rows.append(values)
    array = np.asarray(rows, dtype=float).reshape(-1, len(columns))
    return {name: array[:, k] for k, name in enumerate(columns)}


def _tracks_from_table(
    table: dict[str, np.ndarray], where: str, kind: AgentKind, offset_m: tuple[float, float]
) -> tuple[DutTrack, ...]:
    ids = table["id"].astype(np.int64)
    frames = table["frame"].astype(np.int64)
    if np.any(frames < 1):
        raise DataFormatError(f"{where}: frame numbers must be >= 1")
    tracks = []
    for track_id in np.unique(ids):
        rows = np.flatnonzero(ids == track_id)
        order = rows[np.argsort(frames[rows], kind="stable")]
        frame = frames[order]
        if np.any(np.diff(frame) == 0):
            raise DataFormatError(f"{where}: id {track_id} has two rows for frame {frame[np.diff(frame) == 0][0]}")
        xy = np.stack([table["x_est"][order] + offset_m[0], table["y_est"][order] + offset_m[1]], axis=1)
        if kind == AgentKind.VEHICLE:
            heading = table["psi_est"][order]
            speed = table["vel_est"][order]
        else:
            vx, vy = table["vx_est"][order], table["vy_est"][order]
            heading = np.arctan2(vy, vx)
            speed = np.hypot(vx, vy)
        tracks.append(DutTrack(int(track_id), kind, frame, xy, heading, speed))
    return tuple(tracks)


def _read_offsets(source: DutSource) -> dict[str, tuple[float, float, float, float]]:
    where = source.describe(_OFFSETS)
    text = source.read_text(_OFFSETS)
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is None or any(c not in reader.fieldnames for c in _OFFSET_COLUMNS):
        raise DataFormatError(f"{where}: expected columns {', '.join(_OFFSET_COLUMNS)}, got {reader.fieldnames}")
    offsets = {}
    for row_number, row in enumerate(reader, start=2):
        try:
            values = tuple(float(row[c]) for c in _OFFSET_COLUMNS[1:])
        except (TypeError, ValueError):
            raise DataFormatError(f"{where}: row {row_number}: non-numeric crop values {row}") from None
        offsets[row["clip"].strip()] = values  # type: ignore[assignment]
    return offsets  # type: ignore[return-value]


def _read_ratio(source: DutSource, clip: str) -> float:
    member = f"{_RATIO_DIR}/{clip}_ratio_pixel2meter.txt"
    text = source.read_text(member).strip()
    try:
        ratio = float(text.split()[0])
    except (ValueError, IndexError):
        raise DataFormatError(f"{source.describe(member)}: expected one number, got {text[:40]!r}") from None
    if not (np.isfinite(ratio) and ratio > 0):
        raise DataFormatError(f"{source.describe(member)}: pixels per metre must be positive, got {ratio}")
    return ratio


def load_dut(path: str | Path, clips: Sequence[str] | None = None, scene: str | None = None) -> list[DutClip]:
    """Load DUT clips into the common frame.

    Parameters
    ----------
    path : str or Path
        ``DUT.zip`` or the extracted folder (see :class:`DutSource`).
    clips : sequence of str, optional
        Clip names to load (e.g. ``["intersection_02"]``); all clips with a vehicle file if None.
    scene : {"intersection", "roundabout"}, optional
        Keep only clips of this scene; ``"intersection"`` is the crosswalk.

    Returns
    -------
    list of DutClip
        In the order of ``clips`` (sorted by name when ``clips`` is None).

    Raises
    ------
    DataFormatError
        For a missing path, file or column, a non-numeric or non-finite value (naming file and
        row), a clip absent from ``crop_offsets.csv``, or an unknown clip name.
    """
    if scene is not None and scene not in ("intersection", "roundabout"):
        raise DataFormatError(f"unknown DUT scene {scene!r}; expected 'intersection' or 'roundabout'")
    with DutSource(path) as source:
        available = source.clip_names()
        if clips is None:
            names = available
        else:
            names = list(clips)
            unknown = [c for c in names if c not in available]
            if unknown:
                raise DataFormatError(
                    f"{source.path}: no vehicle trajectories for clip(s) {', '.join(unknown)}; "
                    f"available: {', '.join(available) or 'none'}"
                )
        if scene is not None:
            names = [n for n in names if n.startswith(scene + "_")]
        if not names:
            raise DataFormatError(f"{source.path}: no DUT clips to load (scene={scene}, clips={clips})")
        offsets = _read_offsets(source)
        return [_load_clip(source, name, offsets) for name in names]


def _load_clip(source: DutSource, name: str, offsets: dict[str, tuple[float, float, float, float]]) -> DutClip:
    if name not in offsets:
        raise DataFormatError(f"{source.describe(_OFFSETS)}: no crop offset for clip {name}")
    x0, y0, w, h = offsets[name]
    ratio = _read_ratio(source, name)
    offset_m = (x0 / ratio, y0 / ratio)
    veh_member = f"{_TRAJ_DIR}/{name}_traj_veh_filtered.csv"
    ped_member = f"{_TRAJ_DIR}/{name}_traj_ped_filtered.csv"
    veh_where = source.describe(veh_member)
    vehicles = _tracks_from_table(
        _parse_table(source.read_text(veh_member), veh_where, _VEH_COLUMNS, ("id", "frame")),
        veh_where,
        AgentKind.VEHICLE,
        offset_m,
    )
    has_ped = source.exists(ped_member)
    if not has_ped and name not in KNOWN_MISSING_PEDESTRIAN_FILES:
        raise DataFormatError(f"{source.describe(ped_member)}: file is missing")
    pedestrians: tuple[DutTrack, ...] = ()
    if has_ped:
        ped_where = source.describe(ped_member)
        pedestrians = _tracks_from_table(
            _parse_table(source.read_text(ped_member), ped_where, _PED_COLUMNS, ("id", "frame")),
            ped_where,
            AgentKind.PEDESTRIAN,
            offset_m,
        )
    return DutClip(
        name=name,
        fps=DUT_FPS,
        pixels_per_m=ratio,
        crop_offset_px=(x0, y0),
        crop_size_px=(w, h),
        vehicles=vehicles,
        pedestrians=pedestrians,
        has_pedestrian_file=has_ped,
    )


def infer_dut_crosswalk(clips: Sequence[DutClip], config: CrosswalkInferenceConfig | None = None) -> CrosswalkEstimate:
    """Infer the crossing band from all given clips at once (they share the common frame).

    Parked vehicles are left out of the road estimate; see
    :func:`pasmap.datasets.crosswalk.infer_crosswalk` for the method.
    """
    vehicles = [v for clip in clips for v in clip.vehicles if not v.is_parked]
    pedestrians = [p.xy_m for clip in clips for p in clip.pedestrians]
    return infer_crosswalk(
        [v.xy_m for v in vehicles],
        [v.heading_rad for v in vehicles],
        [v.speed_mps for v in vehicles],
        pedestrians,
        config,
        source=", ".join(sorted({c.name for c in clips}))[:200] or "DUT",
    )
