"""``pasmap data fetch jaad``: verification on local zips, and a fast, helpful failure offline."""

from __future__ import annotations

import socket
import time
import zipfile
from pathlib import Path

import pytest

from pasmap.cli import main
from pasmap.datasets import fetch
from pasmap.errors import DataFormatError, PasmapError

FIXTURE = Path(__file__).parent / "fixtures" / "jaad" / "JAAD-mini"


def _zip_fixture(path: Path, *, drop: str | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for file in sorted(FIXTURE.rglob("*")):
            rel = file.relative_to(FIXTURE).as_posix()
            if file.is_file() and rel != drop:
                z.write(file, "JAAD-master/" + rel)
    return path


def test_verify_accepts_the_official_layout(tmp_path: Path) -> None:
    info = fetch.verify_jaad_zip(_zip_fixture(tmp_path / "a.zip"))
    assert info["n_videos"] == 2 and info["root"] == "JAAD-master/"
    import hashlib

    assert info["sha256"] == hashlib.sha256((tmp_path / "a.zip").read_bytes()).hexdigest()


def test_verify_refuses_other_files(tmp_path: Path) -> None:
    (tmp_path / "x.zip").write_bytes(b"<html>rate limited</html>")
    with pytest.raises(DataFormatError, match="not a valid zip"):
        fetch.verify_jaad_zip(tmp_path / "x.zip")
    with zipfile.ZipFile(tmp_path / "y.zip", "w") as z:
        z.writestr("other/readme.txt", "hello")
    with pytest.raises(DataFormatError, match="not the JAAD repository"):
        fetch.verify_jaad_zip(tmp_path / "y.zip")
    incomplete = _zip_fixture(tmp_path / "z.zip", drop="annotations_traffic/video_0061_traffic.xml")
    with pytest.raises(DataFormatError, match="missing annotations_traffic/video_0061_traffic.xml"):
        fetch.verify_jaad_zip(incomplete)


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_offline_fails_fast_with_instructions(tmp_path: Path) -> None:
    url = f"http://127.0.0.1:{_closed_port()}/JAAD-master.zip"
    start = time.perf_counter()
    with pytest.raises(
        PasmapError,
        match=r"cannot download the JAAD annotations.*github.com/ykotseruba/JAAD.*JAAD-master\.zip",
    ):
        fetch.fetch_jaad(tmp_path / "dest", url=url, timeout_s=2.0)
    assert time.perf_counter() - start < 10.0
    assert not (tmp_path / "dest" / "JAAD-master.zip").exists()


def test_download_of_a_local_zip_is_verified_and_stored(tmp_path: Path) -> None:
    source = _zip_fixture(tmp_path / "src.zip")
    target = fetch.fetch_jaad(tmp_path / "dest", url=source.as_uri(), timeout_s=5.0)
    assert target == tmp_path / "dest" / "JAAD-master.zip"
    assert target.read_bytes() == source.read_bytes()
    digest = (tmp_path / "dest" / "JAAD-master.zip.sha256").read_text().split()[0]
    assert digest == fetch.verify_jaad_zip(target)["sha256"]
    assert [p.name for p in (tmp_path / "dest").iterdir() if p.name.endswith(".part")] == []


def test_download_of_something_else_is_refused_and_removed(tmp_path: Path) -> None:
    (tmp_path / "page.html").write_text("<html>not a zip</html>")
    with pytest.raises(DataFormatError, match="not a valid zip"):
        fetch.fetch_jaad(tmp_path / "dest", url=(tmp_path / "page.html").as_uri())
    assert list((tmp_path / "dest").iterdir()) == []


def test_cli_prints_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    monkeypatch.setattr(fetch, "JAAD_URL", f"http://127.0.0.1:{_closed_port()}/x.zip")
    monkeypatch.setattr(fetch.fetch_jaad, "__defaults__", (fetch.JAAD_URL, 2.0))
    status = main(["data", "fetch", "jaad", "--dest", str(tmp_path), "--timeout", "2"])
    err = capsys.readouterr().err
    assert status == 2
    assert err.startswith("pasmap: error: cannot download") and err.count("\n") == 1
