"""Shared test fixtures: the location of the real data in ``../shared/data``.

Where the data is absent, a real-data test is skipped with the reason, except under continuous
integration (``CI=true``), where it fails: a CI run that skipped them would pass without having
checked anything on real data.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

REPO_ROOT = Path(__file__).resolve().parents[1]

#: SHA-256 of the DUT.zip (Yang et al. 2019 crosswalk release) whose counts the real-data tests
#: state as facts: 17 intersection clips, 5,025 frames at 23.98 fps, 42 vehicle tracks (18 parked),
#: 774 pedestrian tracks. Another file is another dataset version: those facts do not apply to it.
DUT_ZIP_SHA256 = "db516b49744efbd63f0a0373488a6adb050bed3e1ac2c8cd09647745270aefb0"


def _on_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def _missing(reason: str) -> None:
    """Skip the test, or fail it on CI."""
    if _on_ci():
        pytest.fail(f"{reason}; CI=true needs the real data", pytrace=False)
    pytest.skip(reason)


def _shared_data_dir() -> Path:
    override = os.environ.get("PASMAP_SHARED_DATA")
    return Path(override) if override else REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data_dir() -> Path:
    """``../shared/data`` beside the checkout; skips the test (fails it on CI) when it is absent."""
    path = _shared_data_dir()
    if not path.is_dir():
        _missing(f"real data not available: {path} does not exist (set PASMAP_SHARED_DATA)")
    return path


@pytest.fixture(scope="session")
def jaad_zip(shared_data_dir: Path) -> Path:
    """The shared JAAD annotation zip."""
    path = shared_data_dir / "jaad" / "JAAD-trainval.zip"
    if not path.is_file():
        _missing(f"JAAD data not available: {path} is missing")
    return path


@pytest.fixture(scope="session")
def dut_zip(shared_data_dir: Path) -> Path:
    """The shared DUT zip."""
    path = shared_data_dir / "dut" / "DUT.zip"
    if not path.is_file():
        _missing(f"DUT data not available: {path} is missing")
    return path


def sha256_of(path: Path) -> str:
    """SHA-256 of a file, as ``sha256sum`` prints it."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@pytest.fixture(scope="session")
def dut_zip_version(dut_zip: Path) -> Path:
    """The shared DUT.zip, checked to be the version (:data:`DUT_ZIP_SHA256`) whose counts tests pin."""
    found = sha256_of(dut_zip)
    if found != DUT_ZIP_SHA256:
        pytest.fail(
            f"{dut_zip}: sha256 {found}, not the DUT version {DUT_ZIP_SHA256} whose counts these tests "
            "state; check the new version's counts and update them with its checksum",
            pytrace=False,
        )
    return dut_zip
