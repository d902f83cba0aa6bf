"""Loading JAAD 2.0 annotations: find the files in a zip or folder, read each video, use the cache.

Reads ``annotations/``, ``annotations_vehicle/``, ``annotations_traffic/`` and ``split_ids/`` of the
public annotation repository (``ykotseruba/JAAD``), from the downloaded zip or an extracted folder.
Each XML file is read by :mod:`pasmap.datasets.jaad.xml_reader` (one safe parser); the records are
those of :mod:`pasmap.datasets.jaad.records`; the cache is :mod:`pasmap.datasets.jaad.cache`.
"""

from __future__ import annotations

import hashlib
import os
import re
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from pasmap.datasets.jaad.cache import LOADER_VERSION, default_cache_dir, read_cache, write_cache
from pasmap.datasets.jaad.records import JaadBoxes, JaadDataset, JaadVideo
from pasmap.datasets.jaad.xml_reader import read_annotation, read_traffic, read_vehicle
from pasmap.errors import DataFormatError

__all__ = ["load_jaad"]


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
                    names += [p.relative_to(path).as_posix() for p in path.glob(f"{sub}{kind}/*.xml")]
                names += [p.relative_to(path).as_posix() for p in path.glob(f"{sub}split_ids/*/*.txt")]
        else:
            raise DataFormatError(f"{path}: no such file or folder (expected the JAAD zip or folder)")
        roots = sorted({n[: -len(m.group(0))] for n in names if (m := _ANNOTATION_NAME.search(n)) is not None})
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


def _video_files(video_id: str) -> tuple[str, str, str]:
    return (
        f"annotations/{video_id}.xml",
        f"annotations_vehicle/{video_id}_vehicle.xml",
        f"annotations_traffic/{video_id}_traffic.xml",
    )


def _load_video(source: _Source, video_id: str) -> JaadVideo:
    ann, veh, tra = _video_files(video_id)
    for rel in (veh, tra):
        if rel not in source.names:
            raise DataFormatError(f"{source.describe(rel)}: missing (needed for {video_id})")
    where = source.describe(ann)
    meta, columns = read_annotation(source.read(ann), where)
    if meta.video_id != video_id:
        raise DataFormatError(f"{where}: <name> is {meta.video_id!r}, expected {video_id!r}")
    action = read_vehicle(source.read(veh), source.describe(veh), meta.n_frames)
    road, (crossing, sign, stop, light) = read_traffic(source.read(tra), source.describe(tra), meta.n_frames)
    track_labels = np.asarray(columns.track_labels, dtype=np.int8)
    # CVAT marks boxes of objects that left the view as outside (JAAD 2.0 has none: no copies then)
    keep = ~columns.outside if columns.outside.any() else slice(None)
    boxes = JaadBoxes(
        frame=columns.frame[keep],
        track=columns.track[keep],
        label=track_labels[columns.track[keep]],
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
        track_labels=track_labels,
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


def load_jaad(
    path: str | os.PathLike[str],
    *,
    videos: Iterable[str] | None = None,
    cache: bool = False,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: bool = False,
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
        present = sorted(n[len("annotations/") : -len(".xml")] for n in source.names if _VIDEO_FILE.fullmatch(n))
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
            key = hashlib.sha256(f"{Path(path).resolve()}\0{','.join(wanted)}\0{LOADER_VERSION}".encode()).hexdigest()[
                :24
            ]
            cache_file = Path(cache_dir or default_cache_dir()) / f"jaad-{key}.npz"
            cached = read_cache(cache_file, fingerprint, str(path))
            if cached is not None:
                return cached
        iterator: Iterable[str] = wanted
        if progress:
            from tqdm import tqdm

            iterator = tqdm(wanted, desc="JAAD videos", unit="video", leave=False)
        loaded = tuple(_load_video(source, v) for v in iterator)
        dataset = JaadDataset(videos=loaded, splits=_read_splits(source), source=str(path))
        if cache_file is not None:
            write_cache(cache_file, dataset, fingerprint)
        return dataset
    finally:
        source.close()
