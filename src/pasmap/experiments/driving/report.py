"""``driving.md``: the driving study's tables, from its saved results only."""

from __future__ import annotations

from typing import Any

from pasmap.experiments.io import markdown_table

__all__ = ["driving_markdown", "results_table"]

_LABELS = {
    "oracle": "oracle (true pedestrian)",
    "ignore_occlusions": "ignore occlusions (hidden = free)",
    "phantom": "phantom (standard grid, hidden = 0.5)",
    "map_prior": "map prior (calibrated, distance only)",
    "people_as_sensors": "people as sensors (calibrated, all features)",
    "best": "best sensor model",
}


def _ci(value: float | None, ci: list[float | None], fmt: str = ".2f", pct: bool = False) -> str:
    if value is None:
        return "n/a"
    scale = 100.0 if pct else 1.0
    unit = "%" if pct else ""
    lo, hi = ci
    if lo is None or hi is None:
        return f"{value * scale:{fmt}}{unit}"
    return f"{value * scale:{fmt}}{unit} [{lo * scale:{fmt}}, {hi * scale:{fmt}}]"


def results_table(table: dict[str, Any]) -> str:
    """Per policy at its validation-chosen tau: rates with Wilson intervals, time lost with a bootstrap interval."""
    rows: list[list[str]] = []
    order = [p for p in _LABELS if p in table["policies"]] + [p for p in table["policies"] if p not in _LABELS]
    for name in order:
        m = table["policies"][name]
        label: str = _LABELS.get(name) or name
        if name == "best":
            label += f" ({table['best_model']['chosen']})"
        tau = "n/a" if m["tau"] is None else f"{m['tau']:g}"
        rows.append(
            [
                label,
                tau,
                f"{m['collision_count']} ({_ci(m['collision_rate'], m['collision_rate_ci95'], '.1f', True)})",
                f"{m['near_miss_count']} ({_ci(m['near_miss_rate'], m['near_miss_rate_ci95'], '.1f', True)})",
                _ci(m["time_lost_s_mean"], m["time_lost_s_ci95"]),
                _ci(m["hard_brake_rate"], m["hard_brake_rate_ci95"], ".1f", True),
                f"{m['peak_jerk_mps3_mean']:.1f}",
                str(m["timeout_count"]),
            ]
        )
    return markdown_table(
        [
            "Policy",
            "tau",
            "collisions (rate [95% CI])",
            "near misses (rate [95% CI])",
            "time lost vs oracle [s]",
            "hard-brake share",
            "mean peak jerk [m/s^3]",
            "timeouts",
        ],
        rows,
    )


def paired_table(table: dict[str, Any]) -> str:
    """Paired time-lost differences over the same test trials (mean [95% paired bootstrap interval])."""
    rows = []
    for name, d in table["paired_time_lost"].items():
        a, b = name.split("-")
        lo, hi = d["ci95"]
        rows.append(
            [
                f"{a} - {b}",
                f"{d['time_lost_s_mean']:+.2f} [{lo:+.2f}, {hi:+.2f}]",
                f"{d['near_miss_count_difference']:+d}",
            ]
        )
    return markdown_table(["Difference", "time lost [s]", "near misses (count difference)"], rows)


def driving_markdown(table: dict[str, Any]) -> str:
    """The whole report."""
    text = "# Driving on the maps: a closed-loop ego on pasmap's occupancy estimates\n\n"
    text += (
        f"Seed {table['seed']}, {table['n_trials']} trials ({table['n_train_trials']} fit the sensor models "
        f"open loop, {table['n_validation_trials']} choose tau and the best sensor model, "
        f"{table['n_test_trials']} test trials, {table['n_test_trials_with_pedestrian']} of them with a pedestrian). "
        "Every policy drives every test trial (paired). tau per map policy was chosen on the validation trials: the "
        "fastest setting with no collision and a near-miss rate no higher than phantom's "
        f"({table['phantom_validation_near_miss_rate'] * 100:.1f}% on validation). Intervals: Wilson 95% for rates, "
        "bootstrap 95% over test trials for times.\n\n"
    )
    text += results_table(table)
    text += "\n## Paired differences (test trials)\n\n" + paired_table(table)
    col, val = table["collisions_test"], table["collisions_validation"]
    text += (
        f"\nCollisions on test (validation) trials: oracle {col['oracle']} ({val['oracle']}), ignore occlusions "
        f"{col['ignore_occlusions']} ({val['ignore_occlusions']}), phantom {col['phantom']} ({val['phantom']}).\n"
    )
    text += "\n## tau chosen on validation trials\n\n"
    rows = []
    for policy, sel in table["tau_selection"].items():
        for g in sel["validation_grid"]:
            rows.append(
                [
                    policy,
                    f"{g['tau']:g}",
                    str(g["collisions"]),
                    f"{g['near_miss_rate'] * 100:.1f}%",
                    f"{g['mean_time_to_pass_s']:.2f}",
                    "**chosen**" if g["tau"] == sel["tau"] else "",
                ]
            )
    text += markdown_table(["Policy", "tau", "collisions", "near-miss rate", "mean time to pass [s]", ""], rows)
    text += "\n## Best sensor model (validation frame AP, open loop)\n\n"
    best = table["best_model"]
    text += markdown_table(
        ["Candidate", "validation frame AP", ""],
        [
            [c["name"], f"{c['validation_frame_ap']:.3f}", "**chosen**" if c["name"] == best["chosen"] else ""]
            for c in best["candidates"]
        ],
    )
    return text
