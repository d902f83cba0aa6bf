"""Saved models on disk: npz arrays (never pickle) plus a JSON description with a format version.

A saved estimator is a directory with two files:

* ``model.json`` -- format name and version, the package version, the estimator's class and its
  full configuration, its plain fitted attributes (numbers, shapes), one entry per fitted
  component (the k-means encoder, the sensor model: any object with ``state_arrays()``,
  ``state_meta()`` and a classmethod ``from_state(arrays, meta)``), the SHA-256 of the npz and
  free-form ``extra`` metadata (how the model was fitted);
* ``arrays.npz`` -- every array, written and read with ``allow_pickle=False``.

Components are found again by class name among the public names of
:mod:`pasmap.sensor_models` and :class:`pasmap.actionlets.ActionletEncoder`, so every sensor
model the package exports saves and loads without this module knowing it. Every problem with a
file (missing, truncated, damaged, foreign, another format version) is a
:class:`pasmap.errors.PasmapError` naming the file.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.errors import PasmapError

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "SavedEstimator",
    "config_from_json",
    "read_estimator",
    "write_estimator",
]

FORMAT_NAME = "pasmap-model"
#: Bumped whenever the layout of ``model.json`` / ``arrays.npz`` changes incompatibly.
FORMAT_VERSION = 1
JSON_NAME = "model.json"
NPZ_NAME = "arrays.npz"
_PLAIN = (bool, int, float, str, type(None))


@dataclass(frozen=True)
class SavedEstimator:
    """What :func:`read_estimator` found in a model directory.

    Attributes
    ----------
    estimator : str
        Class name of the saved estimator.
    config : dict
        Its configuration, as written (JSON values).
    attributes : dict
        Fitted attributes: plain JSON values, ndarrays, and rebuilt components.
    extra : dict
        Free-form metadata written with the model.
    """

    estimator: str
    config: dict[str, Any]
    attributes: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)


def _component_classes() -> dict[str, type]:
    import pasmap.sensor_models as sensor_models
    from pasmap.actionlets import ActionletEncoder

    classes: dict[str, type] = {"ActionletEncoder": ActionletEncoder}
    for name in getattr(sensor_models, "__all__", ()):
        obj = getattr(sensor_models, name, None)
        if isinstance(obj, type) and hasattr(obj, "from_state"):
            classes[name] = obj
    return classes


def _jsonable(value: Any) -> bool:
    if isinstance(value, _PLAIN):
        return not (isinstance(value, float) and not np.isfinite(value))
    if isinstance(value, list | tuple):
        return all(_jsonable(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _jsonable(v) for k, v in value.items())
    return False


def _plain(value: Any) -> Any:
    """numpy scalars -> Python scalars, tuples -> lists (recursively)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def write_estimator(
    directory: str | Path,
    estimator_name: str,
    config: dict[str, Any],
    fitted: dict[str, Any],
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a fitted estimator to ``directory`` (created if needed; its two files replaced).

    Parameters
    ----------
    directory : str or Path
    estimator_name : str
        Class name of the estimator (checked again on reading).
    config : dict
        The full configuration as JSON values.
    fitted : dict
        Fitted attributes by name: ndarrays, JSON values, or components with ``state_arrays``,
        ``state_meta`` and ``from_state``.
    extra : dict, optional
        JSON metadata (how the model was fitted).

    Returns
    -------
    Path
        The directory.

    Raises
    ------
    PasmapError
        If an attribute cannot be saved without pickle, or the directory cannot be written.
    """
    out = Path(directory)
    arrays: dict[str, NDArray[Any]] = {}
    attributes: dict[str, Any] = {}
    array_names: list[str] = []
    components: dict[str, Any] = {}
    known = _component_classes()
    for name, value in sorted(fitted.items()):
        if isinstance(value, np.ndarray):
            if value.dtype == object:
                raise PasmapError(f"cannot save attribute {name}: object arrays need pickle")
            arrays[f"attr.{name}"] = value
            array_names.append(name)
        elif hasattr(value, "state_arrays") and hasattr(value, "state_meta"):
            cls = type(value).__name__
            if known.get(cls) is not type(value):
                raise PasmapError(f"cannot save attribute {name}: {cls} is not a public sensor model or encoder")
            component: Any = value
            state = component.state_arrays()
            for key, arr in state.items():
                arr = np.asarray(arr)
                if arr.dtype == object:
                    raise PasmapError(f"cannot save {name}.{key}: object arrays need pickle")
                arrays[f"{name}.{key}"] = arr
            components[name] = {"class": cls, "meta": _plain(component.state_meta()), "arrays": sorted(state)}
        elif _jsonable(_plain(value)):
            attributes[name] = _plain(value)
        else:
            raise PasmapError(f"cannot save attribute {name} of type {type(value).__name__} without pickle")
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as allow_pickle
    payload = buffer.getvalue()
    document = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "pasmap_version": _package_version(),
        "estimator": estimator_name,
        "config": _plain(config),
        "attributes": attributes,
        "array_attributes": array_names,
        "components": components,
        "npz_sha256": hashlib.sha256(payload).hexdigest(),
        "extra": _plain(extra or {}),
    }
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / NPZ_NAME).write_bytes(payload)
        (out / JSON_NAME).write_text(json.dumps(document, indent=2, sort_keys=True) + "\n")
    except OSError as error:
        raise PasmapError(f"cannot write model to {out}: {error}") from error
    return out


def _package_version() -> str:
    from pasmap import __version__

    return __version__


def read_estimator(directory: str | Path, estimator_name: str) -> SavedEstimator:
    """Read what :func:`write_estimator` wrote, checking format, version, checksum and shapes.

    Raises
    ------
    PasmapError
        Naming the file, when it is missing, truncated, damaged, foreign, of another format
        version or estimator, or when a component cannot be rebuilt.
    """
    folder = Path(directory)
    json_path, npz_path = folder / JSON_NAME, folder / NPZ_NAME
    if not folder.is_dir():
        raise PasmapError(f"{folder}: not a model directory (expected {JSON_NAME} and {NPZ_NAME} in it)")
    try:
        document = json.loads(json_path.read_text(encoding="utf-8"))
    except FileNotFoundError as error:
        raise PasmapError(f"{json_path}: missing (not a saved pasmap model?)") from error
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise PasmapError(f"{json_path}: not readable as a pasmap model description ({error})") from error
    if not isinstance(document, dict) or document.get("format") != FORMAT_NAME:
        raise PasmapError(f"{json_path}: not a pasmap model file (format {_get(document, 'format')!r})")
    version = document.get("format_version")
    if version != FORMAT_VERSION:
        raise PasmapError(
            f"{json_path}: model format version {version!r} (written by pasmap "
            f"{document.get('pasmap_version')!r}); this pasmap reads version {FORMAT_VERSION}"
        )
    if document.get("estimator") != estimator_name:
        raise PasmapError(f"{json_path}: holds a {document.get('estimator')!r}, not a {estimator_name}")
    try:
        payload = npz_path.read_bytes()
    except OSError as error:
        raise PasmapError(f"{npz_path}: cannot read the model's arrays ({error})") from error
    if hashlib.sha256(payload).hexdigest() != document.get("npz_sha256"):
        raise PasmapError(f"{npz_path}: damaged or truncated (checksum does not match {json_path.name})")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise PasmapError(f"{npz_path}: not a readable npz archive ({error})") from error
    try:
        attributes: dict[str, Any] = {k: _tuples(v) for k, v in dict(document["attributes"]).items()}
        for name in document["array_attributes"]:
            attributes[name] = arrays[f"attr.{name}"]
        known = _component_classes()
        for name, spec in document["components"].items():
            cls = known.get(spec["class"])
            if cls is None:
                raise PasmapError(f"{json_path}: component {name} is a {spec['class']!r}, unknown to this pasmap")
            state = {key: arrays[f"{name}.{key}"] for key in spec["arrays"]}
            attributes[name] = cls.from_state(state, spec["meta"])  # type: ignore[attr-defined]
        config = dict(document["config"])
        extra = dict(document.get("extra", {}))
    except PasmapError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise PasmapError(f"{json_path}: inconsistent model description ({type(error).__name__}: {error})") from error
    return SavedEstimator(estimator_name, config, attributes, extra)


def _tuples(value: Any) -> Any:
    """JSON lists back to tuples (fitted shapes and configuration fields are tuples)."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def config_from_json(cls: type, data: dict[str, Any], source: str | Path) -> Any:
    """Rebuild a frozen configuration dataclass from its saved fields.

    Raises
    ------
    PasmapError
        Naming ``source``, for fields this version does not know or values it rejects.
    """
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise PasmapError(
            f"{source}: {cls.__name__} fields {unknown} are unknown to this pasmap (saved by another version?)"
        )
    try:
        return cls(**{k: _tuples(v) for k, v in data.items()})
    except (TypeError, ValueError) as error:
        raise PasmapError(f"{source}: invalid {cls.__name__} ({error})") from error


def _get(document: Any, key: str) -> Any:
    return document.get(key) if isinstance(document, dict) else None
