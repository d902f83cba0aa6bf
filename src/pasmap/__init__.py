"""pasmap: people as sensors for imputing occluded maps (Afolabi et al., IROS 2018).

The public names are re-exported here. Importing the package has no side effects and stays light:
the names below that pull in scikit-learn or the simulator are imported on first use
(PEP 562 ``__getattr__``).

>>> from pasmap import PeopleAsSensors, ImputationConfig, InverseSensorModel  # doctest: +SKIP
"""

from __future__ import annotations

from importlib import import_module

from pasmap.errors import DataFormatError, PasmapError

__version__ = "0.10.2"

#: Public name -> module that defines it (imported lazily).
_LAZY = {
    "CellState": "pasmap.lidar",
    "EpisodeFrames": "pasmap.pipeline",
    "GridGeometry": "pasmap.grid",
    "ImputationConfig": "pasmap.imputation",
    "InverseSensorModel": "pasmap.lidar",
    "Lidar": "pasmap.lidar",
    "MappingConfig": "pasmap.pipeline",
    "NotFittedError": "pasmap.imputation",
    "PeopleAsSensors": "pasmap.imputation",
    "StudyConfig": "pasmap.sim",
    "image_similarity": "pasmap.metrics",
    "image_similarity_batch": "pasmap.metrics",
    "map_episode": "pasmap.pipeline",
    "simulate_study": "pasmap.sim",
}

__all__ = [
    "CellState",
    "DataFormatError",
    "EpisodeFrames",
    "GridGeometry",
    "ImputationConfig",
    "InverseSensorModel",
    "Lidar",
    "MappingConfig",
    "NotFittedError",
    "PasmapError",
    "PeopleAsSensors",
    "StudyConfig",
    "__version__",
    "image_similarity",
    "image_similarity_batch",
    "map_episode",
    "simulate_study",
]


def __getattr__(name: str) -> object:  # object, not typing.Any: importing pasmap stays light
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pasmap' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
