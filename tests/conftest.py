"""Shared test fixtures: the location of the real data in ``../shared/data`` (skipped when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

REPO_ROOT = Path(__file__).resolve().parents[1]


def _shared_data_dir() -> Path:
    override = os.environ.get("PASMAP_SHARED_DATA")
    return Path(override) if override else REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data_dir() -> Path:
    """``../shared/data`` beside the checkout; skips the test with a reason when it is absent."""
    path = _shared_data_dir()
    if not path.is_dir():
        pytest.skip(f"real data not available: {path} does not exist (set PASMAP_SHARED_DATA)")
    return path


@pytest.fixture(scope="session")
def jaad_zip(shared_data_dir: Path) -> Path:
    """The shared JAAD annotation zip."""
    path = shared_data_dir / "jaad" / "JAAD-trainval.zip"
    if not path.is_file():
        pytest.skip(f"JAAD data not available: {path} is missing")
    return path


@pytest.fixture(scope="session")
def dut_zip(shared_data_dir: Path) -> Path:
    """The shared DUT zip."""
    path = shared_data_dir / "dut" / "DUT.zip"
    if not path.is_file():
        pytest.skip(f"DUT data not available: {path} is missing")
    return path
