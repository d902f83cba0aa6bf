"""The ``.npz`` cache of a parsed JAAD dataset (never pickle; read with ``allow_pickle=False``).

The file holds the records as flat arrays plus a fingerprint of the source files; a cache whose
fingerprint or version differs, or that cannot be read, is ignored (and then rebuilt by the loader).
"""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import numpy as np

from pasmap.datasets.jaad.records import JaadBoxes, JaadDataset, JaadVideo

__all__ = ["LOADER_VERSION", "default_cache_dir", "read_cache", "write_cache"]

#: Bumped whenever the records or the cache layout change (old caches are then ignored).
LOADER_VERSION = "jaad-2"


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/pasmap`` or ``~/.cache/pasmap``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pasmap"


_VIDEO_STR = ("video_id", "time_of_day", "weather", "location", "road_type")
_VIDEO_INT = ("width_px", "height_px", "n_frames")
_FRAME_ARRAYS = ("action", "ped_crossing", "ped_sign", "stop_sign", "traffic_light")
_BOX_ARRAYS = ("frame", "track", "label", "occlusion", "occluded", "ltrb_px")


def write_cache(cache_file: Path, dataset: JaadDataset, fingerprint: str) -> None:
    """Write ``dataset`` to ``cache_file`` atomically; a cache that cannot be written is skipped."""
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
        arrays[f"frame_{name}"] = np.concatenate([getattr(x, name) for x in v]) if v else np.zeros(0)
    for name in _BOX_ARRAYS:
        arrays[f"box_{name}"] = np.concatenate([getattr(x.boxes, name) for x in v]) if v else np.zeros(0)
    arrays["video_n_boxes"] = np.array([len(x.boxes) for x in v], dtype=np.int64)
    arrays["video_n_tracks"] = np.array([len(x.track_ids) for x in v], dtype=np.int64)
    arrays["track_ids"] = np.array([t for x in v for t in x.track_ids], dtype=str)
    arrays["track_labels"] = np.concatenate([x.track_labels for x in v]) if v else np.zeros(0, np.int8)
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


def read_cache(cache_file: Path, fingerprint: str, source: str) -> JaadDataset | None:
    """The cached dataset, or ``None`` when absent, stale (other fingerprint) or damaged."""
    if not cache_file.is_file():
        return None
    try:
        with np.load(cache_file, allow_pickle=False) as z:
            if str(z["version"]) != LOADER_VERSION or str(z["fingerprint"]) != fingerprint:
                return None
            a = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError):
        return None  # a damaged cache is rebuilt, never trusted
    try:
        return _dataset_from_arrays(a, source)
    except (ValueError, KeyError, IndexError, TypeError):
        return None  # arrays that do not fit together: rebuilt, never trusted


def _dataset_from_arrays(a: dict[str, np.ndarray], source: str) -> JaadDataset:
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
                **{name: a[f"frame_{name}"][fs] for name in _FRAME_ARRAYS},  # type: ignore[arg-type]  # mypy matches **dict to every field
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
