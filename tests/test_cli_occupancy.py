"""Smoke test of ``pasmap reproduce occupancy --quick``: files, schema, determinism, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pasmap.cli import main

KEYS = {"avg", "t0", "t_half", "t_end"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("occupancy")
    assert main(["reproduce", "occupancy", "--quick", "--out", str(out), "--no-progress", "--workers", "2"]) == 0
    return out


def test_files_and_schema(quick_run):
    for name in (
        "table1.json",
        "table1.md",
        "config.json",
        "fig4_driver_model.png",
        "fig5_examples.png",
        "fig6_similarity_over_time.png",
    ):
        assert (quick_run / name).is_file(), name
        assert (quick_run / name).stat().st_size > 0
    table = json.loads((quick_run / "table1.json").read_text())
    assert set(table["methods"]) >= {"standard_grid", "people_as_sensors"}
    for method in table["methods"].values():
        assert set(method) == KEYS
        assert all(isinstance(v, float) and v >= 0 for v in method.values())
    for key in ("n_train_trials", "n_test_trials", "n_test_maps", "k", "seed"):
        assert isinstance(table[key], int)
    assert table["n_train_trials"] + table["n_validation_trials"] + table["n_test_trials"] == 60
    assert table["seed"] == 0
    config = json.loads((quick_run / "config.json").read_text())
    assert config["n_trials"] == 60 and config["threshold"] == 0.6


def _markdown_rows(text: str) -> dict[str, list[str]]:
    """Rows of every Markdown table in ``text``, by their first cell."""
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and not set(cells[0]) <= {"-"}:
            rows.setdefault(cells[0], cells[1:])
    return rows


def test_table1_markdown_shows_the_json_numbers(quick_run):
    """Every pasmap row of Table I in table1.md is the run's own numbers (to the 3 decimals printed)."""
    table = json.loads((quick_run / "table1.json").read_text())
    rows = _markdown_rows((quick_run / "table1.md").read_text())
    ours = {
        "Standard grid, pasmap": table["methods"]["standard_grid"],
        "People as sensors (our work), pasmap": table["methods"]["people_as_sensors"],
        **{f"{name} (variant), pasmap": values for name, values in table["variants"].items()},
    }
    for label, values in ours.items():
        printed = [float(x) for x in rows[label][:4]]
        expected = [values[k] for k in ("avg", "t0", "t_half", "t_end")]
        assert printed == pytest.approx(expected, abs=5e-4), label


EVIDENCE_KEYS = {
    "pedestrian_cell_auroc",
    "pedestrian_cell_ap",
    "frame_auroc",
    "frame_ap",
    "lead_time_s_mean",
    "lead_time_s_median",
    "lead_time_s_mean_not_seen_before_hidden",
    "lead_share_of_oracle",
    "warned_before_lidar_share",
    "false_warning_trial_share",
    "false_warning_share",
    "warning_threshold",
}
#: Per-method keys that are not plain floats.
EVIDENCE_EXTRA = {"false_warning_share_ci95", "n_false_warnings"}
RULES_AND_CEILINGS = {"rule_speed_drop", "rule_mean_decel_1s", "always_warn", "driver_reaction_oracle"}


def test_people_as_sensors_beats_the_standard_grid_on_what_it_adds(quick_run):
    """Table I in kind, on what the penalty cannot decide: psi on frames neither map pays the
    empty-class penalty for, and the ranking of hidden cells (the standard grid's is chance)."""
    table = json.loads((quick_run / "table1.json").read_text())
    honest = table["psi_empty_penalty"]
    standard = honest["standard_grid"]["avg_without_penalty_frames"]
    for name in ("people_as_sensors", "people_as_sensors_calibrated"):
        assert honest[name]["empty_penalty_frame_share"] == 0.0, name
        assert honest[name]["avg_without_penalty_frames"] < standard, name
    hidden = table["hidden_cells"]
    assert hidden["standard_grid"]["auroc"] == pytest.approx(0.5)
    assert hidden["people_as_sensors_calibrated"]["auroc"] > 0.6


def test_driver_evidence_block_schema(quick_run):
    table = json.loads((quick_run / "table1.json").read_text())
    for block_name in ("driver_evidence", "driver_evidence_leave_one_subject_out"):
        block = table[block_name]
        assert block["reference"] == "people_as_sensors_calibrated_distance_only"
        assert block["reference"] in block["methods"]
        assert RULES_AND_CEILINGS <= set(block["methods"])
        assert block["false_warning_target"] == 0.1 and block["false_warning_rule"] == "trials"
        for name, values in block["methods"].items():
            assert set(values) == EVIDENCE_KEYS | EVIDENCE_EXTRA
            # No map, no pedestrian-cell scores: null in JSON for the rules and ceilings.
            no_cells = {"pedestrian_cell_auroc", "pedestrian_cell_ap"} if name in RULES_AND_CEILINGS else set()
            assert all(values[k] is None for k in no_cells)
            assert all(isinstance(values[k], float) for k in EVIDENCE_KEYS - no_cells)
            low, high = values["false_warning_share_ci95"]
            assert low <= values["false_warning_share"] <= high
        for name, paired in block["paired_vs_reference"].items():
            assert name != block["reference"]
            assert set(paired) == {"pedestrian_cell_ap", "frame_ap", "lead_time_s_mean"}
            for key, (estimate, low, high) in paired.items():
                if name in RULES_AND_CEILINGS and key == "pedestrian_cell_ap":
                    assert estimate is None  # no map
                    continue
                assert low <= estimate + 1e-12 and estimate <= high + 1e-12
    # The standard grid knows nothing about hidden cells: chance ranking, no warnings.
    standard = table["driver_evidence"]["methods"]["standard_grid"]
    assert standard["frame_auroc"] == 0.5 and standard["lead_time_s_mean"] == 0.0
    assert (quick_run / "fig_lead_time.png").stat().st_size > 0
    honest = table["psi_empty_penalty"]["standard_grid"]
    assert honest["avg_without_penalty_frames"] <= honest["avg"]


def test_ceilings_bound_every_method(quick_run):
    """always_warn >= driver_reaction_oracle >= the mean lead of every method whose warning budget held.

    always_warn warns at the first hidden step, the earliest any warning can: it bounds every
    method. The oracle bounds what reading the driver can tell a method that warns no more often
    than its target without a pedestrian; one that warns more often also warns early in trials
    with a pedestrian without reading the driver (on the quick run's 24 test trials without a
    pedestrian this happens), and only always_warn bounds it.
    """
    table = json.loads((quick_run / "table1.json").read_text())
    for block_name in ("driver_evidence", "driver_evidence_leave_one_subject_out"):
        block = table[block_name]
        methods = block["methods"]
        always, oracle = (
            methods["always_warn"]["lead_time_s_mean"],
            methods["driver_reaction_oracle"]["lead_time_s_mean"],
        )
        assert always >= oracle > 0
        assert methods["driver_reaction_oracle"]["false_warning_share"] == 0.0
        assert methods["driver_reaction_oracle"]["lead_share_of_oracle"] == 1.0
        assert methods["always_warn"]["false_warning_share"] == 1.0
        held = 0
        for name, values in methods.items():
            assert values["lead_time_s_mean"] <= always + 1e-12, name
            if values["false_warning_share"] <= block["false_warning_target"]:
                held += 1
                assert values["lead_time_s_mean"] <= oracle + 1e-12, name
        assert held >= 3


def test_same_seed_same_numbers(quick_run, tmp_path):
    # A different worker count must not change a digit.
    assert main(["reproduce", "occupancy", "--quick", "--out", str(tmp_path), "--no-progress", "--workers", "1"]) == 0
    for name in ("table1.json", "table1.md", "config.json"):
        first = (quick_run / name).read_text()
        second = (tmp_path / name).read_text()
        if name == "config.json":
            first, second = (json.loads(t) for t in (first, second))
            first.pop("workers"), second.pop("workers")
        assert first == second, name


def test_bad_arguments(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "occupancy", "--trials", "-5", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "positive integer" in capsys.readouterr().err
    assert main(["reproduce", "occupancy", "--trials", "5", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "at least 10" in capsys.readouterr().err


def test_redraw_gives_the_run_s_figures_byte_for_byte(quick_run, tmp_path, monkeypatch, capsys):
    """``pasmap plot occupancy`` draws every PNG of the run from its saved files alone: no model is
    asked for a posterior, no trial is mapped, and every PNG has the run's bytes."""
    import pasmap.imputation
    import pasmap.pipeline
    from pasmap.experiments.occupancy import figure_data

    def no_computing(*_args, **_kwargs):
        raise AssertionError("a figure was computed, not drawn from saved results")

    monkeypatch.setattr(pasmap.imputation.PeopleAsSensors, "posterior", no_computing)
    monkeypatch.setattr(pasmap.pipeline, "map_episode", no_computing)
    monkeypatch.setattr(figure_data, "map_episode", no_computing)
    monkeypatch.setattr(figure_data, "collect", no_computing)
    drawn = tmp_path / "redrawn"
    assert main(["plot", "occupancy", "--from", str(quick_run), "--out", str(drawn)]) == 0
    capsys.readouterr()
    run_pngs = sorted(p.name for p in quick_run.glob("*.png"))
    assert run_pngs == sorted(p.name for p in drawn.glob("*.png"))
    assert len(run_pngs) == 6
    for name in run_pngs:
        assert (drawn / name).read_bytes() == (quick_run / name).read_bytes(), name


@pytest.mark.parametrize("missing", ["figure_data.json", "figure_data.npz"])
def test_redraw_names_the_missing_file_and_the_command_that_writes_it(quick_run, tmp_path, capsys, missing):
    import shutil

    source = tmp_path / "results"
    shutil.copytree(quick_run, source)
    (source / missing).unlink()
    assert main(["plot", "occupancy", "--from", str(source), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert missing in err and "pasmap reproduce occupancy" in err
