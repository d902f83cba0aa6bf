"""The release files agree with the package: version, licence, citation, changelog."""

from __future__ import annotations

import tomllib
from pathlib import Path

import yaml

from pasmap import __version__

REPO = Path(__file__).resolve().parents[1]


def test_version_licence_citation_and_changelog_agree():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert project["version"] == __version__
    assert project["license"] == "MIT" and (REPO / "LICENSE").read_text().startswith("MIT License\n")
    citation = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert citation["version"] == __version__ and citation["license"] == "MIT"
    assert citation["preferred-citation"]["title"] == "People as Sensors: Imputing Maps from Human Actions"
    headings = [line for line in (REPO / "CHANGELOG.md").read_text().splitlines() if line.startswith("## ")]
    assert headings[0] == f"## {__version__}" and "## 0.1.0" in headings
