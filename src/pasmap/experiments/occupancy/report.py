"""``table1.json`` and ``table1.md`` from the scored test trials (no fitting here)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pasmap.errors import PasmapError
from pasmap.evaluation import TrialScores, summarise_psi
from pasmap.evaluation.driver_evidence import ThresholdChoice, choice_record
from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.evaluation.warning_rules import CEILINGS, RULES
from pasmap.experiments.evidence_report import driver_evidence_markdown
from pasmap.experiments.io import markdown_table
from pasmap.experiments.occupancy.config import (
    PAPER_TABLE1,
    PEDESTRIAN_REFERENCE,
    REFERENCE,
    OccupancyExperimentConfig,
)
from pasmap.experiments.scoring import HistogramSums, TrialResult
from pasmap.variants import VARIANTS

__all__ = ["add_driver_evidence", "table1", "table1_markdown"]


def _honest_psi(results: Sequence[TrialResult], name: str) -> dict[str, float]:
    psi = np.concatenate([r.psi[name] for r in results])
    empty = np.concatenate([r.empty_penalty[name] for r in results])
    return {
        "avg": float(psi.mean()),
        "empty_penalty_frame_share": float(empty.mean()),
        "avg_without_penalty_frames": float(psi[~empty].mean()) if (~empty).any() else float("nan"),
    }


def table1(
    config: OccupancyExperimentConfig,
    k: int,
    k_search: list[dict[str, float]],
    split: dict[str, list[int]],
    results: Sequence[TrialResult],
    sums: HistogramSums,
    n_train_maps: int,
    tuning: dict[str, Any],
    clamps: dict[str, Any],
    loso_tuning: dict[str, Any],
) -> dict[str, Any]:
    """Table I and the scores beside it, with the options chosen (``table1.json`` before its
    driver-evidence blocks, :func:`add_driver_evidence`)."""
    if not results:
        raise PasmapError("no test trials to score: use more --trials")
    names = ["standard_grid", *VARIANTS]
    methods: dict[str, Any] = {}
    hidden: dict[str, Any] = {}
    for name in names:
        trials = [TrialScores(r.episode_id, r.psi[name], r.tau) for r in results]
        methods[name] = summarise_psi(trials)
        auroc = sums.auroc["hidden"][name]
        ped = sums.auroc["pedestrian"][name]
        detection = sums.auroc["detection"][name]
        hidden[name] = {
            "auroc": auroc.auroc,
            "brier": auroc.brier,
            "pedestrian_auroc": ped.auroc,
            "pedestrian_brier": ped.brier,
            "hidden_pedestrian_detection_auroc": detection.auroc,
        }
    honest = {name: _honest_psi(results, name) for name in names}

    by_behaviour: dict[str, Any] = {}
    for behaviour in sorted({r.behaviour for r in results}):
        chosen = [r for r in results if r.behaviour == behaviour]
        by_behaviour[behaviour] = {
            "n_trials": len(chosen),
            **{name: summarise_psi([TrialScores(r.episode_id, r.psi[name], r.tau) for r in chosen]) for name in names},
        }
    by_subject: dict[str, Any] = {}
    for group in sorted({r.group for r in results}):
        chosen = [r for r in results if r.group == group]
        by_subject[group] = {
            name: summarise_psi([TrialScores(r.episode_id, r.psi[name], r.tau) for r in chosen])["avg"]
            for name in names
        }
    return {
        "methods": {"standard_grid": methods["standard_grid"], "people_as_sensors": methods["people_as_sensors"]},
        "frames_without_occupied_cell": {name: honest[name]["empty_penalty_frame_share"] for name in names},
        "psi_empty_penalty": honest,
        "variants": {name: methods[name] for name in VARIANTS if name != "people_as_sensors"},
        "hidden_cells": hidden,
        "by_pedestrian_behaviour": by_behaviour,
        "by_subject_avg": by_subject,
        "paper": PAPER_TABLE1,
        "k": int(k),
        "k_search": k_search,
        "seed": config.seed,
        "n_trials": config.n_trials,
        "n_train_trials": len(split["train"]),
        "n_validation_trials": len(split["validation"]),
        "n_test_trials": len(split["test"]),
        "n_train_maps": int(n_train_maps),
        "n_test_maps": int(sums.counts["n_maps"]),
        "n_test_hidden_cells": int(sums.counts["n_hidden"]),
        "n_test_hidden_occupied_cells": int(sums.counts["n_hidden_occupied"]),
        "n_test_hidden_dynamic_cells": int(sums.counts["n_hidden_dynamic"]),
        "threshold": config.threshold,
        "tuning": tuning,
        "prior_clamp": clamps,
        "leave_one_subject_out_tuning": loso_tuning,
    }


def add_driver_evidence(
    table: dict[str, Any],
    config: OccupancyExperimentConfig,
    results: Sequence[TrialResult],
    methods: list[str],
    warning: dict[str, float],
    choices: dict[str, ThresholdChoice],
    loso_methods: list[str],
    loso_warning: dict[str, dict[str, float]],
    loso_choices: dict[str, dict[str, Any]],
) -> None:
    """Add the driver-evidence blocks (split by trial, leave one subject out) to ``table``.

    Scores of the test trials at the warning thresholds fixed before them, paired bootstrap
    differences against the distance-only reference (and the pedestrian layer's own reference),
    and how each threshold was fixed.
    """
    target = config.max_false_warning_share
    reported = [*methods, *RULES, *CEILINGS]
    table["driver_evidence"] = driver_evidence_block(
        [r.evidence for r in results], reported, REFERENCE, warning, config.n_bootstrap, config.seed, target
    )
    table["driver_evidence"]["warning_threshold_calibration"] = {
        "rule": "lowest threshold whose one-sided Clopper-Pearson upper bound of the calibration false-warning "
        "share is within the target",
        "calibration_trials": "out-of-fold: training and validation trials",
        "n_folds": config.threshold_folds,
        "fit_stride": config.threshold_fit_stride,
        "confidence": config.warning_confidence,
        "target": target,
        "methods": {m: choice_record(c) for m, c in choices.items()},
    }
    loso_reported = [*loso_methods, *RULES, *CEILINGS]
    loso_trials = [r.loso_evidence for r in results if r.loso_evidence is not None]
    table["driver_evidence_leave_one_subject_out"] = driver_evidence_block(
        loso_trials, loso_reported, REFERENCE, loso_warning, config.n_bootstrap, config.seed, target
    )
    table["driver_evidence_leave_one_subject_out"]["warning_threshold_by_subject"] = loso_warning
    table["driver_evidence_leave_one_subject_out"]["warning_threshold_calibration"] = {
        "calibration_trials": "each other subject's training and validation trials, scored by models fitted "
        "without that subject and without the held-out one",
        "fit_stride": config.threshold_fit_stride,
        "confidence": config.warning_confidence,
        "target": target,
        "by_subject": loso_choices,
    }
    for key, trials, warn in (
        ("driver_evidence", [r.evidence for r in results], warning),
        ("driver_evidence_leave_one_subject_out", loso_trials, loso_warning),
    ):
        pair = ["pedestrian_layer_calibrated", PEDESTRIAN_REFERENCE]
        table[key]["paired_vs_pedestrian_layer_reference"] = driver_evidence_block(
            trials, pair, PEDESTRIAN_REFERENCE, {m: warn[m] for m in pair}, config.n_bootstrap, config.seed, target
        )["paired_vs_reference"]


def table1_markdown(table: dict[str, Any]) -> str:
    """Table I laid out like the paper's, with the paper's numbers beside ours."""
    keys = ["avg", "t0", "t_half", "t_end"]
    label = {"standard_grid": "Standard grid", "people_as_sensors": "People as sensors (our work)"}
    rows = []
    for name in ("standard_grid", "people_as_sensors"):
        ours = table["methods"][name]
        paper = table["paper"][name]
        rows.append([label[name] + ", pasmap", *[f"{ours[k]:.3f}" for k in keys]])
        rows.append([label[name] + ", paper", *[f"{paper[k]:.3f}" for k in keys]])
    for name, values in table["variants"].items():
        rows.append([f"{name} (variant), pasmap", *[f"{values[k]:.3f}" for k in keys]])
    text = "# Case 1 on the simulator: what the driver tells us, then Table I\n\n"
    if "driver_evidence" in table:
        text += driver_evidence_markdown(table["driver_evidence"], "Driver evidence, split by trial")
        text += "\n" + driver_evidence_markdown(
            table["driver_evidence_leave_one_subject_out"], "Driver evidence, a new driver (leave one subject out)"
        )
        text += "\n"
    text += "## Table I: image similarity psi of occupancy grids (lower is better)\n\n"
    text += markdown_table(["Method", "Avg.", "t = 0", "t = T/2", "t = T"], rows)
    text += (
        f"\n{table['n_test_trials']} test trials ({table['n_test_maps']} maps), sensor model from "
        f"{table['n_train_trials']} training trials ({table['n_train_maps']} maps), k = {table['k']}, "
        f"seed {table['seed']}. Paper: 1,440 trials of a human-subject driving-simulator study; "
        "pasmap: its own crosswalk simulator.\n"
    )
    text += (
        "\nShare of test frames whose thresholded map has no occupied cell while the truth has some (psi "
        "then adds its fixed penalty of 2 (rows + cols) = 100): "
        + ", ".join(f"{n} {v:.1%}" for n, v in table["frames_without_occupied_cell"].items())
        + ".\n"
    )
    if "psi_empty_penalty" in table:
        text += "\n## psi with and without the frames that pay the empty-class penalty\n\n"
        text += markdown_table(
            ["Method", "psi avg", "share of frames paying the penalty", "psi avg without those frames"],
            [
                [
                    n,
                    f"{v['avg']:.3f}",
                    f"{v['empty_penalty_frame_share']:.1%}",
                    f"{v['avg_without_penalty_frames']:.3f}",
                ]
                for n, v in table["psi_empty_penalty"].items()
            ],
        )
    text += "\n## Hidden cells (unknown in the standard grid): how well the map ranks them\n\n"
    hidden_rows = [
        [
            n,
            f"{v['auroc']:.3f}",
            f"{v['brier']:.4f}",
            f"{v['pedestrian_auroc']:.3f}",
            f"{v['pedestrian_brier']:.4f}",
            f"{v['hidden_pedestrian_detection_auroc']:.3f}",
        ]
        for n, v in table["hidden_cells"].items()
    ]
    text += markdown_table(
        [
            "Method",
            "AUROC, all hidden",
            "Brier, all hidden",
            "AUROC, hidden off the static map",
            "Brier, hidden off the static map",
            "AUROC, frame has a hidden pedestrian",
        ],
        hidden_rows,
    )
    text += (
        "\nHidden cells off the static map are those no shelter or building covers: only a pedestrian "
        f"can occupy them ({table['n_test_hidden_dynamic_cells']} cell-frames). The last column scores each "
        "frame by its largest occupancy probability among those cells and asks whether a pedestrian is "
        "hidden there: knowing only where the car is cannot tell these frames apart.\n"
    )
    if table.get("by_subject_avg"):
        text += "\n## Average psi by subject (test trials)\n\n"
        subject_names = ["standard_grid", "people_as_sensors", "people_as_sensors_calibrated"]
        subject_rows = [
            [subject, *[f"{values[n]:.3f}" if n in values else "-" for n in subject_names]]
            for subject, values in table["by_subject_avg"].items()
        ]
        text += markdown_table(
            ["Subject", "Standard grid", "People as sensors", "People as sensors, calibrated"], subject_rows
        )
    text += "\n## Average psi by pedestrian behaviour\n\n"
    beh_rows = [
        [
            b,
            str(v["n_trials"]),
            f"{v['standard_grid']['avg']:.3f}",
            f"{v['people_as_sensors']['avg']:.3f}",
            f"{v['people_as_sensors_calibrated']['avg']:.3f}",
        ]
        for b, v in table["by_pedestrian_behaviour"].items()
    ]
    text += markdown_table(
        ["Pedestrian", "Test trials", "Standard grid", "People as sensors", "People as sensors, calibrated"],
        beh_rows,
    )
    if table.get("tuning"):
        text += "\n## Options chosen by cross-validation over the training subjects\n\n"
        text += markdown_table(
            ["Variant", "spatial pooling sigma [cells]", "decision threshold"],
            [[n, f"{v['spatial_sigma_cells']:g}", f"{v['threshold']:.2f}"] for n, v in table["tuning"].items()],
        )
    if table["k_search"]:
        text += "\n## Grid search of k (validation trials)\n\n"
        text += markdown_table(
            ["k", "validation psi (paper recipe, chooses k)", "validation psi (calibrated)"],
            [
                [str(r["k"]), f"{r['validation_psi']:.4f}", f"{r['validation_psi_calibrated']:.4f}"]
                for r in table["k_search"]
            ],
        )
    return text
