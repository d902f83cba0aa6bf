"""JAAD 2.0 annotations -> pasmap records (one adapter; reads the official layout only).

- :mod:`~pasmap.datasets.jaad.records`: the typed, array-backed records and annotation codes;
- :mod:`~pasmap.datasets.jaad.xml_reader`: one safe XML parser (lxml, no DTD, no entities, no
  network) and the readers of the three per-video files;
- :mod:`~pasmap.datasets.jaad.cache`: the ``.npz`` cache (never pickle);
- :mod:`~pasmap.datasets.jaad.loader`: :func:`load_jaad` over a zip or a folder.
"""

from pasmap.datasets.jaad.cache import LOADER_VERSION, default_cache_dir
from pasmap.datasets.jaad.loader import load_jaad
from pasmap.datasets.jaad.records import (
    BoxLabel,
    JaadBoxes,
    JaadDataset,
    JaadVideo,
    Occlusion,
    TrafficLight,
    VehicleAction,
)

__all__ = [
    "LOADER_VERSION",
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
