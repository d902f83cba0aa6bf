"""The driving study's results: ``driving.json`` from the closed-loop rows, ``driving.md`` from that table.

:func:`build_table` turns the per-(trial, setting) metrics rows into the results (tau chosen per
map policy on validation trials, test trials scored at it, with Wilson and bootstrap intervals);
the Markdown is drawn from those results only.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from pasmap.evaluation.bootstrap import mean_interval, paired_difference, wilson_interval
from pasmap.experiments.driving.config import MAP_POLICIES, PAIRED, PHANTOM_TAU, REFERENCE, DrivingConfig
from pasmap.experiments.io import markdown_table

__all__ = ["build_table", "choose_tau", "driving_markdown", "paired_table", "results_table", "summarise"]


def _rows_of(rows: list[dict[str, Any]], policy: str, tau: float | None, trials: list[int]) -> list[dict[str, Any]]:
    by_trial = {r["trial"]: r for r in rows if r["policy"] == policy and r["tau"] == tau}
    return [by_trial[i] for i in trials]


def _rate(rows: list[dict[str, Any]], key: str) -> float:
    return sum(bool(r[key]) for r in rows) / len(rows) if rows else float("nan")


def choose_tau(
    rows: list[dict[str, Any]], policy: str, taus: tuple[float, ...], trials: list[int], reference_near_miss: float
) -> tuple[float, str, list[dict[str, Any]]]:
    """tau of ``policy`` on the validation ``trials``: fastest with no collision and a near-miss rate <= the reference.

    Without such a tau: the fewest collisions, then near misses, then the fastest ("fallback").
    Ties go to the smaller (more cautious) tau. Returns tau, how it was chosen, and the grid.
    """
    grid = []
    for tau in taus:
        mine = _rows_of(rows, policy, tau, trials)
        grid.append(
            {
                "tau": tau,
                "collisions": sum(r["collision"] for r in mine),
                "near_miss_rate": _rate(mine, "near_miss"),
                "mean_time_to_pass_s": float(np.mean([r["time_to_pass_s"] for r in mine])),
            }
        )
    eligible = [g for g in grid if g["collisions"] == 0 and g["near_miss_rate"] <= reference_near_miss + 1e-12]
    if eligible:
        best = min(eligible, key=lambda g: (round(g["mean_time_to_pass_s"], 9), g["tau"]))
        return float(best["tau"]), "fastest with no collision and near misses <= phantom", grid
    best = min(
        grid,
        key=lambda g: (g["collisions"], round(g["near_miss_rate"], 12), round(g["mean_time_to_pass_s"], 9), g["tau"]),
    )
    return float(best["tau"]), "fallback: no tau met the rule; fewest collisions, then near misses, then fastest", grid


def summarise(rows: list[dict[str, Any]], reference: list[dict[str, Any]], n_boot: int, seed: int) -> dict[str, Any]:
    """Rates with Wilson intervals, mean time lost against the reference with a bootstrap interval."""
    n = len(rows)
    out: dict[str, Any] = {"n_trials": n}
    for key, name in (
        ("collision", "collision"),
        ("near_miss", "near_miss"),
        ("hard_brake", "hard_brake"),
        ("timed_out", "timeout"),
    ):
        k = sum(bool(r[key]) for r in rows)
        lo, hi = wilson_interval(k, n)
        out[f"{name}_count"] = k
        out[f"{name}_rate"] = k / n if n else float("nan")
        out[f"{name}_rate_ci95"] = [lo, hi]
    lost = [r["time_to_pass_s"] - q["time_to_pass_s"] for r, q in zip(rows, reference, strict=True)]
    mean, lo, hi = mean_interval(lost, n_boot, seed)
    out["time_lost_s_mean"], out["time_lost_s_ci95"] = mean, [lo, hi]
    out["time_to_pass_s_mean"] = float(np.mean([r["time_to_pass_s"] for r in rows]))
    out["peak_jerk_mps3_mean"] = float(np.mean([r["peak_jerk_mps3"] for r in rows]))
    distances = [r["min_distance_m"] for r in rows if r["min_distance_m"] is not None]
    out["min_distance_m_median"] = float(np.median(distances)) if distances else None
    ttcs = [r["min_ttc_s"] for r in rows if r["min_ttc_s"] is not None]
    out["min_ttc_s_median"] = float(np.median(ttcs)) if ttcs else None
    out["trials_with_in_path_ttc"] = len(ttcs)
    return out


def build_table(
    config: DrivingConfig,
    rows: list[dict[str, Any]],
    split: dict[str, list[int]],
    candidates: list[dict[str, Any]],
    chosen: dict[str, Any],
    best_is_pas: bool,
) -> dict[str, Any]:
    """The results as plain data (``driving.json``): choices on validation, scores on test."""
    val, test = split["validation"], split["test"]
    phantom_val = _rows_of(rows, "phantom", PHANTOM_TAU, val)
    reference_nm = _rate(phantom_val, "near_miss")
    taus: dict[str, float | None] = {"oracle": None, "ignore_occlusions": None, "phantom": PHANTOM_TAU}
    selection: dict[str, Any] = {}
    for policy in MAP_POLICIES:
        chosen_tau, how, grid = choose_tau(rows, policy, config.taus, val, reference_nm)
        taus[policy] = chosen_tau
        selection[policy] = {"tau": chosen_tau, "rule": how, "validation_grid": grid}
    ref_test = _rows_of(rows, REFERENCE, None, test)
    policies: dict[str, Any] = {}
    test_rows: dict[str, list[dict[str, Any]]] = {}
    for policy, policy_tau in taus.items():
        mine = _rows_of(rows, policy, policy_tau, test)
        test_rows[policy] = mine
        policies[policy] = {"tau": policy_tau, **summarise(mine, ref_test, config.n_bootstrap, config.seed)}
    paired = {}
    for a, b in PAIRED:
        lost_a = [r["time_to_pass_s"] for r in test_rows[a]]
        lost_b = [r["time_to_pass_s"] for r in test_rows[b]]
        mean, lo, hi = paired_difference(lost_a, lost_b, config.n_bootstrap, config.seed)
        nm = sum(r["near_miss"] for r in test_rows[a]) - sum(r["near_miss"] for r in test_rows[b])
        paired[f"{a}-{b}"] = {"time_lost_s_mean": mean, "ci95": [lo, hi], "near_miss_count_difference": nm}
    curves: dict[str, list[dict[str, Any]]] = {}
    for policy in ("oracle", "ignore_occlusions", "phantom", *MAP_POLICIES):
        grid_taus: list[float | None] = list(config.taus) if policy in MAP_POLICIES else [taus[policy]]
        curves[policy] = []
        for grid_tau in grid_taus:
            mine = _rows_of(rows, policy, grid_tau, test)
            s = summarise(mine, ref_test, config.n_bootstrap, config.seed)
            curves[policy].append(
                {
                    "tau": grid_tau,
                    "near_miss_rate": s["near_miss_rate"],
                    "collision_rate": s["collision_rate"],
                    "time_lost_s_mean": s["time_lost_s_mean"],
                    "chosen": grid_tau == taus[policy],
                }
            )
    with_ped = [i for i, r in zip(test, ref_test, strict=True) if r["behaviour"] != "none"]
    sanity = {
        p: sum(r["collision"] for r in _rows_of(rows, p, taus[p], test))
        for p in ("oracle", "ignore_occlusions", "phantom")
    }
    sanity_val = {
        p: sum(r["collision"] for r in _rows_of(rows, p, taus[p], val))
        for p in ("oracle", "ignore_occlusions", "phantom")
    }
    keep = (
        "trial",
        "behaviour",
        "collision",
        "near_miss",
        "hard_brake",
        "timed_out",
        "min_distance_m",
        "min_ttc_s",
        "time_to_pass_s",
        "peak_jerk_mps3",
    )
    return {
        "seed": config.seed,
        "n_trials": config.n_trials,
        "n_train_trials": len(split["train"]),
        "n_validation_trials": len(val),
        "n_test_trials": len(test),
        "n_test_trials_with_pedestrian": len(with_ped),
        "split": split,
        "reference": REFERENCE,
        "phantom_validation_near_miss_rate": reference_nm,
        "best_model": {
            "chosen": chosen["name"],
            "same_as_people_as_sensors": best_is_pas,
            "criterion": "validation frame AP (open loop, pedestrian layer)",
            "candidates": [{k: c[k] for k in ("family", "k", "name", "validation_frame_ap")} for c in candidates],
        },
        "tau_selection": selection,
        "policies": policies,
        "paired_time_lost": paired,
        "curves_test": curves,
        "collisions_test": sanity,
        "collisions_validation": sanity_val,
        "trials_test": {p: [{k: r[k] for k in keep} for r in test_rows[p]] for p in test_rows},
        "planner": asdict(config.planner),
    }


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
