"""Smoke tests of the simulator's documentation figures and summary."""

from __future__ import annotations

import json

from pasmap.experiments.sim_figures import (
    main,
    plot_peak_deceleration,
    plot_population_checks,
    plot_speed_profiles,
    summarise_study,
)
from pasmap.sim import StudyConfig, simulate_study


def test_figures_and_summary(tmp_path) -> None:
    episodes = simulate_study(StudyConfig(n_trials=40), seed=0)
    for fn, name in (
        (plot_speed_profiles, "a.png"),
        (plot_population_checks, "b.png"),
        (plot_peak_deceleration, "c.png"),
    ):
        out = fn(episodes, tmp_path / name)
        assert out.is_file() and 1_000 < out.stat().st_size < 300_000
    summary = summarise_study(episodes)
    assert summary["n_trials"] == 40
    assert summary["frames"] == sum(ep.n_steps for ep in episodes)
    assert summary["response_fraction_by_behaviour"]["none"]["n_trials"] == 20
    json.dumps(summary)


def test_main_writes_the_figures(tmp_path, capsys) -> None:
    assert main(["--out", str(tmp_path), "--n-trials", "12", "--summary", str(tmp_path / "s.json")]) == 0
    assert (tmp_path / "sim_speed_profiles.png").is_file()
    assert (tmp_path / "sim_population_checks.png").is_file()
    assert (tmp_path / "sim_peak_deceleration.png").is_file()
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["n_trials"] == 12
    assert 0.0 <= summary["peak_decel_0p5s"]["share_above_without_pedestrian"] <= 1.0
    assert "wrote" in capsys.readouterr().out
