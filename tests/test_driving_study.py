"""``pasmap reproduce driving`` end to end on a tiny study: its figure is redrawn from its saved results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pasmap.cli import main
from pasmap.errors import PasmapError
from pasmap.experiments.driving import DrivingConfig, plots, run

pytestmark = pytest.mark.slow  # a whole (tiny) study: about a minute of CPU

#: The smallest study the config allows that leaves validation and test trials (3 per subject).
TINY = DrivingConfig(
    n_trials=15,
    seed=7,
    taus=(0.2,),
    n_actions=3,
    best_candidates=(("kmeans", 3),),
    max_duration_s=5.0,
    n_bootstrap=10,
    workers=1,
    scheduler="synchronous",
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("driving")
    run(TINY, out, progress=False)
    return out


def test_the_run_writes_its_results_and_figure(tiny_run: Path) -> None:
    names = {p.name for p in tiny_run.iterdir()}
    assert {"driving.json", "driving.md", "config.json", "timings.json", "models", *plots.FIGURES} <= names
    table = json.loads((tiny_run / "driving.json").read_text())
    assert table["n_trials"] == 15 and table["n_test_trials"] == 5
    assert set(table["curves_test"]) == {
        "oracle",
        "ignore_occlusions",
        "phantom",
        "map_prior",
        "people_as_sensors",
        "best",
    }


def test_redraw_gives_the_run_s_figure_byte_for_byte(tiny_run: Path, tmp_path: Path) -> None:
    written = plots.redraw(tiny_run, tmp_path)
    assert [p.name for p in written] == list(plots.FIGURES)
    for name in plots.FIGURES:
        assert (tmp_path / name).read_bytes() == (tiny_run / name).read_bytes(), name


def test_pasmap_plot_driving_redraws_from_the_results_folder(
    tiny_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plot", "driving", "--from", str(tiny_run), "--out", str(tmp_path / "figs")]) == 0
    assert (tmp_path / "figs" / plots.FIGURES[0]).read_bytes() == (tiny_run / plots.FIGURES[0]).read_bytes()
    assert "results written to" in capsys.readouterr().err


def test_redraw_without_results_names_the_file_and_the_command(tmp_path: Path) -> None:
    with pytest.raises(PasmapError, match=r"driving\.json is missing; `pasmap reproduce driving"):
        plots.redraw(tmp_path, tmp_path)
