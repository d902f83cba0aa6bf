"""Typed, array-backed JAAD records: enums of the annotation values, boxes, videos, the dataset.

Only the record types live here; reading them from XML is :mod:`pasmap.datasets.jaad.xml_reader`,
caching them is :mod:`pasmap.datasets.jaad.cache`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ACTION_CODES",
    "LABEL_CODES",
    "LIGHT_CODES",
    "OCCLUSION_CODES",
    "BoxLabel",
    "JaadBoxes",
    "JaadDataset",
    "JaadVideo",
    "Occlusion",
    "TrafficLight",
    "VehicleAction",
]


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


#: Annotation value -> code, for each coded attribute.
ACTION_CODES: dict[str, int] = {a.name.lower(): a.value for a in VehicleAction}
LABEL_CODES: dict[str, int] = {a.name.lower(): a.value for a in BoxLabel}
OCCLUSION_CODES: dict[str, int] = {a.name.lower(): a.value for a in Occlusion}
LIGHT_CODES: dict[str, int] = {"n/a": 0, "red": 1, "green": 2}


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
