"""Smoke test of ``pasmap reproduce dut`` on the synthetic fixture: files, JSON schema, determinism
on any engine, figures redrawn from the saved results."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pasmap.cli import main
from pasmap.errors import PasmapError
from pasmap.experiments import engine
from pasmap.experiments.dut import plots
from pasmap.experiments.dut.scoring import InteractionScores, bootstrap_summary

FIXTURE = Path(__file__).parent / "fixtures" / "dut"
FIGURES = ("dut_crossing.png", "dut_fig5_examples.png")
FILES = ("dut_table.json", "dut_table.md", "config.json", *FIGURES, "dut_figure_data.npz")
METHODS = ("standard_grid", "people_as_sensors", "people_as_sensors_calibrated")
PSI_KEYS = ("avg", "t0", "t_half", "t_end")


def _run(out: Path, *engine_options: str) -> int:
    return main(
        [
            "reproduce",
            "dut",
            "--dut",
            str(FIXTURE),
            "--out",
            str(out),
            "--seed",
            "3",
            "--bootstrap",
            "50",
            "--placements",
            "behind_10m,adjacent_lane",
            "--no-progress",
            *engine_options,
        ]
    )


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The same run in this process, fold after fold, and on two worker processes."""
    first, second = tmp_path_factory.mktemp("dut_a"), tmp_path_factory.mktemp("dut_b")
    assert _run(first, "--scheduler", "synchronous") == 0
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(engine, "INLINE_BELOW", 1)  # the fixture's few fold tasks would otherwise run inline
        assert _run(second, "--workers", "2") == 0
    return first, second


def _check_interval(ci: list[float], value: float) -> None:
    """A 95% interval: two finite ends in order, around a finite estimate (JSON writes NaN as null)."""
    assert len(ci) == 2 and all(isinstance(x, float) and np.isfinite(x) for x in (*ci, value)), (ci, value)
    assert ci[0] <= ci[1] and ci[0] - 1e-9 <= value <= ci[1] + 1e-9, (ci, value)


def test_writes_files_with_schema(two_runs: tuple[Path, Path]) -> None:
    out, _ = two_runs
    for name in FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    table = json.loads((out / "dut_table.json").read_text())
    assert set(METHODS) <= set(table["methods"])
    assert table["n_interactions"] == 3 and table["n_frames"] > 100
    assert table["split"] == "leave_one_clip_out"
    for name in METHODS:
        m = table["methods"][name]
        assert set(m["psi"]) == set(PSI_KEYS) and set(m["psi_ci95"]) == set(PSI_KEYS)
        for key in PSI_KEYS:
            assert m["psi"][key] >= 0
        assert 0 <= m["auroc_hidden"] <= 1 and 0 <= m["brier_hidden"] <= 1
        _check_interval(m["auroc_hidden_ci95"], m["auroc_hidden"])
        _check_interval(m["brier_hidden_ci95"], m["brier_hidden"])
    standard = table["methods"]["standard_grid"]
    assert standard["auroc_hidden"] == pytest.approx(0.5) and standard["brier_hidden"] == pytest.approx(0.25)
    assert set(table["placements"]) == {"behind_10m", "adjacent_lane"}
    assert set(table["session_split"]["methods"]) >= set(METHODS)
    assert len(table["folds"]) == 3
    assert all(0 < f["people_as_sensors_calibrated"]["threshold"] < 1 for f in table["folds"])
    assert {"calibrated_prior_only", "calibrated_motion_only"} <= set(table["ablations"])
    config = json.loads((out / "config.json").read_text())
    assert config["experiment"] == "dut" and config["seed"] == 3
    markdown = (out / "dut_table.md").read_text()
    assert "Leave one clip out" in markdown and "adjacent_lane" in markdown


def test_best_sensor_model_is_reported_like_every_method(two_runs: tuple[Path, Path]) -> None:
    out, _ = two_runs
    table = json.loads((out / "dut_table.json").read_text())
    best = "best_sensor_model"
    assert set(table["methods"][best]) == set(table["methods"]["people_as_sensors_calibrated"])
    assert "best_sensor_model_distance_only" in table["ablations"]
    evidence = table["driver_evidence"]
    reference = evidence["reference"]
    assert set(evidence["methods"][best]) == set(evidence["methods"][reference])
    assert set(evidence["paired_vs_reference"][best]) == set(evidence["paired_vs_reference"]["people_as_sensors"])
    clips = {f["held_out"] for f in table["folds"]}
    assert set(evidence["warning_threshold_by_clip"][best]) == clips
    block = table[best]
    assert block["candidates"] == ["kmeans", "gmm", "mlp"]
    assert sum(block["wins"].values()) == len(table["folds"]) and set(block["chosen_by_clip"]) == clips
    assert all(f[best]["chosen"] == block["chosen_by_clip"][f["held_out"]] for f in table["folds"])
    assert set(block["comparisons"]) == {"vs_reference", "speed_and_acceleration_add", "vs_base_rate"}
    for comparison in block["comparisons"].values():
        assert set(comparison) == {
            "against",
            "psi_avg",
            "auroc_hidden",
            "brier_hidden",
            "pedestrian_cell_ap",
            "frame_ap",
            "lead_time_s_mean",
        }
        _check_interval(comparison["auroc_hidden"]["ci95"], comparison["auroc_hidden"]["value"])
        assert len(comparison["frame_ap"]) == 3
    assert block["comparisons"]["vs_reference"]["against"] == reference
    assert best not in table["session_split"]["methods"] and best not in table["placements"]["adjacent_lane"]["methods"]
    assert best in json.loads((out / "config.json").read_text())["methods"]
    assert "Best sensor model, chosen on training clips" in (out / "dut_table.md").read_text()


def test_same_seed_gives_identical_files_on_any_engine(two_runs: tuple[Path, Path]) -> None:
    first, second = two_runs
    for name in FILES:  # config.json names the data path, not --out, so it matches too
        assert (first / name).read_bytes() == (second / name).read_bytes(), name


def test_figures_are_redrawn_from_the_results_alone(two_runs: tuple[Path, Path], tmp_path: Path) -> None:
    first, _ = two_runs
    results = tmp_path / "results"
    results.mkdir()
    for name in FILES:  # the results without the dataset: the figures come from the saved files only
        if name not in FIGURES:
            (results / name).write_bytes((first / name).read_bytes())
    assert main(["plot", "dut", "--from", str(results), "--out", str(tmp_path / "again")]) == 0
    for name in FIGURES:
        assert (tmp_path / "again" / name).read_bytes() == (first / name).read_bytes(), name
    (results / "dut_figure_data.npz").unlink()
    with pytest.raises(PasmapError, match="dut_figure_data.npz.*pasmap reproduce dut"):
        plots.redraw(results, tmp_path / "none")


def test_bad_input_is_a_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "dut", "--dut", str(tmp_path / "missing.zip"), "--out", str(tmp_path / "o")]) == 2
    assert "missing.zip" in capsys.readouterr().err
    code = main(["reproduce", "dut", "--dut", str(FIXTURE), "--out", str(tmp_path / "o"), "--placements", "roof"])
    assert code == 2 and "roof" in capsys.readouterr().err


def test_bootstrap_resamples_interactions_not_frames() -> None:
    def scores(psi: list[float]) -> InteractionScores:
        return InteractionScores(np.array(psi), np.zeros(10, np.int64), np.zeros(10, np.int64), 0.0, 0)

    # one long flat interaction and one short one: the frame-pooled mean weighs frames, the
    # resampling unit is the interaction, so every resample's psi is a mix of whole interactions
    by_method = {"standard_grid": [scores([1.0] * 100), scores([5.0] * 2)]}
    summary = bootstrap_summary(by_method, n_bootstrap=500, seed=0)["standard_grid"]
    assert summary["psi"]["avg"] == pytest.approx((100 + 10) / 102)
    lo, hi = summary["psi_ci95"]["avg"]
    assert lo == pytest.approx(1.0) and hi == pytest.approx(5.0)
    assert summary["psi"]["t0"] == pytest.approx(3.0)
