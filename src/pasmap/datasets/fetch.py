"""``pasmap data fetch jaad [--dest DIR]``: download and verify the public JAAD annotations.

Only the annotation repository (``ykotseruba/JAAD``, MIT licence) is fetched, never the videos.
There is no published checksum, so verification means: a valid zip whose CRCs check, with the
official layout (``annotations/``, ``annotations_vehicle/``, ``annotations_traffic/``, ``split_ids/``,
``LICENSE``); the SHA-256 of what was downloaded is printed and stored beside it for later checks.
Offline, the command fails within seconds and says what to download and where to put it.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import threading
import urllib.request
import zipfile
from pathlib import Path

from pasmap.errors import DataFormatError, PasmapError

__all__ = [
    "JAAD_URL",
    "default_data_dir",
    "fetch_jaad",
    "verify_jaad_zip",
]

JAAD_URL = "https://github.com/ykotseruba/JAAD/archive/refs/heads/master.zip"
JAAD_FILE = "JAAD-master.zip"
_TIMEOUT_S = 10.0
_VIDEO = re.compile(r"(?:^|/)annotations/video_\d{4}\.xml$")


def default_data_dir() -> Path:
    """``$XDG_DATA_HOME/pasmap`` or ``~/.local/share/pasmap``."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "pasmap"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def verify_jaad_zip(path: str | os.PathLike[str]) -> dict:
    """Check that a file is a sound zip of the JAAD annotation repository.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    dict
        ``{"sha256": ..., "n_videos": ..., "root": ...}``.

    Raises
    ------
    DataFormatError
        Not a zip, a corrupt member (CRC), or a layout other than the official one.
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            if bad is not None:
                raise DataFormatError(f"{path}: corrupt member {bad} (CRC mismatch)")
            names = archive.namelist()
    except (zipfile.BadZipFile, OSError, EOFError) as error:
        raise DataFormatError(f"{path}: not a valid zip file ({error})") from None
    videos = [n for n in names if _VIDEO.search(n)]
    if not videos:
        raise DataFormatError(f"{path}: no annotations/video_NNNN.xml inside; not the JAAD repository")
    root = videos[0][: videos[0].index("annotations/")]
    ids = {n.rsplit("/", 1)[1][:-4] for n in videos}
    missing = []
    for vid in sorted(ids):
        for rel in (
            f"annotations_vehicle/{vid}_vehicle.xml",
            f"annotations_traffic/{vid}_traffic.xml",
        ):
            if root + rel not in names:
                missing.append(rel)
    for rel in ("LICENSE", "split_ids/all_videos/train.txt"):
        if root + rel not in names:
            missing.append(rel)
    if missing:
        raise DataFormatError(
            f"{path}: not the official JAAD layout; missing {', '.join(missing[:3])}"
            + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        )
    return {"sha256": _sha256(path), "n_videos": len(ids), "root": root}


def _offline_help(dest: Path, reason: str) -> str:
    return (
        f"cannot download the JAAD annotations ({reason}). Download {JAAD_URL} "
        f"(or clone https://github.com/ykotseruba/JAAD) on a machine that is online, save it as "
        f"{dest / JAAD_FILE}, and run `pasmap reproduce landmarks --jaad {dest / JAAD_FILE}` "
        "(an extracted folder works too)"
    )


def _urlopen_with_deadline(url: str, timeout_s: float):  # noqa: ANN202 - a response
    """``urlopen`` whose whole connection phase (DNS included) ends within ``timeout_s``."""
    box: dict = {}

    def target() -> None:
        try:
            box["response"] = urllib.request.urlopen(url, timeout=timeout_s)  # noqa: S310
        except Exception as error:  # reported to the caller below
            box["error"] = error

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        raise TimeoutError(f"no answer within {timeout_s:g} s")
    if "error" in box:
        raise box["error"]
    return box["response"]


def fetch_jaad(dest: str | os.PathLike[str], *, url: str = JAAD_URL, timeout_s: float = _TIMEOUT_S) -> Path:
    """Download the JAAD annotation zip into ``dest`` and verify it.

    Returns
    -------
    Path
        The verified zip (``dest/JAAD-master.zip``); its SHA-256 is written to ``<zip>.sha256``.

    Raises
    ------
    PasmapError
        Offline, or the download is not the JAAD repository.
    """
    dest = Path(dest)
    target = dest / JAAD_FILE
    try:
        response = _urlopen_with_deadline(url, timeout_s)
    except Exception as error:  # URLError, TimeoutError, OSError, ValueError ...
        raise PasmapError(_offline_help(dest, f"{type(error).__name__}: {error}")) from None
    dest.mkdir(parents=True, exist_ok=True)
    handle, tmp_name = tempfile.mkstemp(prefix=".jaad-", suffix=".part", dir=dest)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(handle, "wb") as out, response:
            for block in iter(lambda: response.read(1 << 16), b""):
                out.write(block)
        info = verify_jaad_zip(tmp)
        os.replace(tmp, target)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        raise PasmapError(_offline_help(dest, f"download interrupted: {error}")) from None
    except DataFormatError:
        tmp.unlink(missing_ok=True)
        raise
    (dest / (JAAD_FILE + ".sha256")).write_text(f"{info['sha256']}  {JAAD_FILE}\n")
    return target
