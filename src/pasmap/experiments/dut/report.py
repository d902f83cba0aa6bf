"""The DUT results table (``dut_table.json``) and its Markdown, from the folds' results; no fitting.

:func:`results_table` puts the scores of every placement and split together with their bootstrap
intervals (:func:`pasmap.experiments.dut.scoring.bootstrap_summary`), the driver-evidence block and
the best-model block; :func:`dut_markdown` writes the tables of ``dut_table.md`` from that table.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pasmap.datasets.crosswalk import CrosswalkEstimate
from pasmap.evaluation.driver_evidence import threshold_rule
from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.experiments.dut.best import best_block, best_markdown
from pasmap.experiments.dut.config import (
    BEST,
    BEST_DISTANCE_ONLY,
    EVIDENCE_REFERENCE,
    FEATURE_ABLATIONS,
    METHODS,
    REFERENCES,
    DutExperimentConfig,
    Placement,
)
from pasmap.experiments.dut.fold_tasks import SplitResult
from pasmap.experiments.dut.prepare import PreparedInteraction
from pasmap.experiments.dut.scoring import bootstrap_summary
from pasmap.experiments.evidence_report import driver_evidence_markdown
from pasmap.experiments.io import markdown_table
from pasmap.lidar import CellState

__all__ = ["LABELS", "best_entry", "dut_markdown", "evidence_entry", "placement_entry", "results_table", "summarise"]


def summarise(split: SplitResult, config: DutExperimentConfig) -> dict[str, dict[str, object]]:
    """Every method of ``split`` with 95% intervals over interactions and paired differences to the references."""
    return bootstrap_summary(split.scores, config.n_bootstrap, config.seed, REFERENCES)


def placement_entry(
    placement: Placement, data: list[PreparedInteraction], summary: dict[str, dict[str, object]]
) -> dict[str, Any]:
    """One row of the per-placement study: the methods every placement scores (``summary``: :func:`summarise`)."""
    main_only = (*FEATURE_ABLATIONS, BEST, BEST_DISTANCE_ONLY)
    return {
        "behind_m": placement.behind_m,
        "left_m": placement.left_m,
        "methods": {name: value for name, value in summary.items() if name not in main_only},
        **_hidden_share(data),
    }


def results_table(
    config: DutExperimentConfig,
    data: list[PreparedInteraction],
    summary: dict[str, dict[str, object]],
    clip_split: SplitResult,
    session_split: SplitResult | None,
    placements: dict[str, Any],
    estimate: CrosswalkEstimate,
    crosswalk_per_fold: dict[str, Any],
    *,
    session_summary: dict[str, dict[str, object]] | None = None,
    evidence_block: dict[str, Any] | None = None,
    best: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """``dut_table.json``: the main placement's clip and session splits, then the per-placement study.

    Parameters
    ----------
    data : list of PreparedInteraction
        The main placement's interactions.
    summary : dict
        :func:`summarise` of ``clip_split``.
    clip_split, session_split : SplitResult
        Its leave-one-clip-out folds (with the driver evidence, and the best model if chosen) and
        its leave-one-session-out folds (None with fewer than two sessions).
    placements : dict
        :func:`placement_entry` of every placement, the main one first.
    session_summary, evidence_block, best : dict, optional
        :func:`summarise` of ``session_split``, :func:`evidence_entry` and :func:`best_entry` of
        ``clip_split`` where already computed (for example side by side); computed here if None.
    """
    main = config.placements[0]
    sessions = sorted({d.group("session") for d in data})
    session: dict[str, Any] = {"split": "leave_one_session_out", "sessions": sessions}
    if session_split is not None:
        session["methods"] = session_summary if session_summary is not None else summarise(session_split, config)
        session["folds"] = session_split.folds
    else:
        session["skipped"] = "fewer than two sessions among the chosen clips"
    headline = [*METHODS[:3], *((BEST,) if BEST in summary else ())]
    table: dict[str, Any] = {
        "methods": {name: summary[name] for name in headline},
        "ablations": {name: value for name, value in summary.items() if name not in headline},
        "split": "leave_one_clip_out",
        "folds": clip_split.folds,
        "session_split": session,
        "main_placement": main.name,
        "n_interactions": len(data),
        "n_frames": int(sum(d.steps.size for d in data)),
        "n_clips": len({d.group("clip") for d in data}),
        "interactions": [_interaction_row(d) for d in data],
        "crosswalk": _crosswalk_dict(estimate),
        **_hidden_share(data),
    }
    table["driver_evidence"] = evidence_block if evidence_block is not None else evidence_entry(clip_split, config)
    if BEST in clip_split.scores:
        table[BEST] = best if best is not None else best_entry(clip_split, config)
    table["placements"] = placements
    table["crosswalk_per_fold"] = crosswalk_per_fold
    table["seed"] = config.seed
    table["n_bootstrap"] = config.n_bootstrap
    return table


def evidence_entry(clip_split: SplitResult, config: DutExperimentConfig) -> dict[str, Any]:
    """The ``driver_evidence`` block of the leave-one-clip-out folds, with their warning thresholds."""
    evidence, warning = clip_split.evidence, clip_split.warning
    names = list(evidence[0].frame_score) if evidence else []
    block = driver_evidence_block(
        evidence,
        names,
        EVIDENCE_REFERENCE,
        warning,
        config.n_bootstrap,
        config.seed,
        config.max_false_warning_share,
    )
    block["warning_confidence"] = config.warning_confidence
    block["warning_threshold_by_clip"] = warning
    block["warning_threshold_rule"] = threshold_rule(evidence)
    return block


def best_entry(clip_split: SplitResult, config: DutExperimentConfig) -> dict[str, Any]:
    """The best-model block (:func:`~pasmap.experiments.dut.best.best_block`) of the leave-one-clip-out folds."""
    return best_block(
        clip_split.scores,
        clip_split.folds,
        clip_split.evidence,
        clip_split.warning,
        config.best_candidates,
        EVIDENCE_REFERENCE,
        "calibrated_prior_only",
        config.n_bootstrap,
        config.seed,
    )


def _interaction_row(d: PreparedInteraction) -> dict[str, Any]:
    e = d.episode
    return {
        "episode_id": e.episode_id, "clip": e.labels["clip"], "session": e.labels["session"],
        "n_frames": int(d.steps.size), "duration_s": float(e.time_s[d.steps[-1]] - e.time_s[d.steps[0]]),
        "n_pedestrians": len(e.pedestrians), "occupied_cells": int((d.truth & d.valid).sum()),
    }  # fmt: skip


def _crosswalk_dict(estimate: CrosswalkEstimate) -> dict[str, Any]:
    cw = estimate.crosswalk
    return {
        "center_xy_m": list(cw.center_xy_m), "line_heading_deg": float(np.degrees(cw.line_heading_rad)),
        "width_m": cw.width_m, "road_heading_deg": float(np.degrees(estimate.road_heading_rad)),
        "walk_heading_deg": float(np.degrees(estimate.walk_heading_rad)),
        "road_extent_m": list(estimate.road_extent_m), "n_crossings": int(estimate.crossing_along_m.size),
        "n_crossings_in_band": int(estimate.in_band.sum()),
    }  # fmt: skip


def _hidden_share(data: list[PreparedInteraction]) -> dict[str, float]:
    occupied = hidden = 0
    for d in data:
        occ = d.truth & d.valid
        occupied += int(occ.sum())
        hidden += int((occ & (d.cell_states == CellState.UNKNOWN)).sum())
    return {"occupied_cells": occupied, "hidden_share_of_occupied": hidden / occupied if occupied else float("nan")}


LABELS = {
    "standard_grid": "Standard grid",
    "people_as_sensors": "People as sensors (paper recipe)",
    "people_as_sensors_calibrated": "People as sensors, calibrated",
    "people_as_sensors_hidden_only": "Paper recipe, hidden cells only (ablation)",
    "calibrated_prior_only": "Calibrated prior, no driver (ablation)",
    "calibrated_distance_only": "Calibrated, distance feature only (ablation)",
    "calibrated_motion_only": "Calibrated, speed and acceleration only (ablation)",
    BEST: "Best sensor model (chosen on training clips)",
    BEST_DISTANCE_ONLY: "Best sensor model, distance feature only (ablation)",
}


def _ci(value: float, ci: Sequence[float], digits: int = 2) -> str:
    return f"{value:.{digits}f} [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"


def _method_rows(methods: dict[str, Any]) -> list[list[str]]:
    rows = []
    order = list(LABELS)
    for name, m in sorted(methods.items(), key=lambda item: order.index(item[0]) if item[0] in order else len(order)):
        rows.append([
            LABELS.get(name, name), *[_ci(m["psi"][k], m["psi_ci95"][k]) for k in ("avg", "t0", "t_half", "t_end")],
            _ci(m["auroc_hidden"], m["auroc_hidden_ci95"], 3), _ci(m["brier_hidden"], m["brier_hidden_ci95"], 3),
        ])  # fmt: skip
    return rows


def dut_markdown(table: dict[str, Any]) -> str:
    """The DUT tables: main placement (clip and session splits) and the per-placement study."""
    header = ["Method", "psi avg", "psi t = 0", "psi t = T/2", "psi t = T", "AUROC hidden", "Brier hidden"]
    methods = {**table["methods"], **table["ablations"]}
    text = "# Case 1 on real drivers: DUT crosswalk\n\n"
    text += (
        f"{table['n_interactions']} observed-driver interactions in {table['n_clips']} clips, "
        f"{table['n_frames']} scored frames; ego {table['main_placement']}; "
        f"95% bootstrap intervals over interactions ({table['n_bootstrap']} resamples). "
        "psi: lower is better; AUROC: higher is better; Brier: lower is better.\n\n"
    )
    if "driver_evidence" in table:
        text += driver_evidence_markdown(
            table["driver_evidence"],
            "Driver evidence, leave one clip out",
            "Trials are interactions. Warning thresholds come from out-of-fold scores of each fold's training "
            "clips; every interaction has a hidden pedestrian at some frame, so the negatives are frames: each "
            "threshold is the lowest whose one-sided 95% Clopper-Pearson upper bound of the share of out-of-fold "
            "frames without a hidden pedestrian that warn is within the target, and the false-warning share "
            "reported is that of the test frames without one.",
        )
        text += "\n"
    if BEST in table:
        text += best_markdown(table[BEST]) + "\n"
    if "crosswalk_per_fold" in table:
        band = table["crosswalk_per_fold"]
        text += (
            f"Crossing band inferred without each clip, against the band from all clips: centre moves at most "
            f"{band['max_center_shift_m']:.2f} m, heading {band['max_abs_heading_change_deg']:.2f} deg, width "
            f"{band['max_abs_width_change_m']:.2f} m.\n\n"
        )
    text += "## Leave one clip out\n\n" + markdown_table(header, _method_rows(methods))
    session = table["session_split"]
    text += "\n## Leave one session out\n\n"
    if "methods" in session:
        text += markdown_table(header, _method_rows(session["methods"]))
    else:
        text += f"Skipped: {session['skipped']}.\n"
    text += "\n## Paired differences (leave one clip out; same bootstrap resamples)\n\n"
    rows = []
    for reference in REFERENCES:
        for name, m in methods.items():
            key = f"delta_vs_{reference}"
            versus_prior = ("people_as_sensors_calibrated", *FEATURE_ABLATIONS, BEST, BEST_DISTANCE_ONLY)
            if key not in m or (reference != "standard_grid" and name not in versus_prior):
                continue
            d = m[key]
            rows.append(
                [
                    f"{LABELS.get(name, name)} minus {LABELS[reference].lower()}",
                    _ci(d["avg"]["value"], d["avg"]["ci95"]),
                    _ci(d["auroc_hidden"]["value"], d["auroc_hidden"]["ci95"], 3),
                    _ci(d["brier_hidden"]["value"], d["brier_hidden"]["ci95"], 3),
                ]
            )
    text += markdown_table(["Difference", "psi avg", "AUROC hidden", "Brier hidden"], rows)
    text += "\n## Per ego placement (leave one clip out)\n\n"
    rows = []
    for pname, p in table["placements"].items():
        for name, m in p["methods"].items():
            rows.append(
                [
                    pname,
                    f"{p['hidden_share_of_occupied']:.2f}",
                    LABELS.get(name, name),
                    _ci(m["psi"]["avg"], m["psi_ci95"]["avg"]),
                    _ci(m["auroc_hidden"], m["auroc_hidden_ci95"], 3),
                    _ci(m["brier_hidden"], m["brier_hidden_ci95"], 3),
                ]
            )
    text += markdown_table(
        ["Ego", "hidden share of occupied cells", "Method", "psi avg", "AUROC hidden", "Brier hidden"], rows
    )
    chosen = table["folds"]
    sigmas = sorted({f["people_as_sensors_calibrated"]["sigma_cells"] for f in chosen})
    thresholds = [f["people_as_sensors_calibrated"]["threshold"] for f in chosen]
    text += (
        f"\nCalibrated options chosen on the training clips of each fold: strength sharing sigma in "
        f"{sigmas} cells, threshold {min(thresholds):.2f}-{max(thresholds):.2f} "
        f"(median {float(np.median(thresholds)):.2f}).\n"
    )
    cw = table["crosswalk"]
    text += (
        f"Crossing band inferred from {cw['n_crossings']} pedestrian crossings: centre "
        f"({cw['center_xy_m'][0]:.1f}, {cw['center_xy_m'][1]:.1f}) m, width {cw['width_m']:.1f} m, "
        f"centre line at {cw['line_heading_deg']:.1f} deg (perpendicular to the road), pedestrians "
        f"walking at {cw['walk_heading_deg']:.1f} deg on average.\n"
    )
    return text
