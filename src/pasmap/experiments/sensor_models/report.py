"""The result table of ``pasmap reproduce sensor-models`` and its Markdown, from plain data."""

from __future__ import annotations

from typing import Any

from pasmap.experiments.io import markdown_table
from pasmap.variants import ModelSpec

__all__ = ["method_summary", "results_table", "sensor_models_markdown"]


def method_summary(
    spec: ModelSpec,
    grid: list[dict[str, Any]],
    psi_avg: float,
    fit_s_per_frame: float,
    validation_frame_ap: float,
    validation_predict_s_per_frame: float,
) -> dict[str, Any]:
    """What the table adds to a chosen model's driver-evidence scores.

    Parameters
    ----------
    spec : ModelSpec
        The chosen grid point.
    grid : list of dict
        The validation grid table (its prediction cost is the model's, where the grid has it).
    psi_avg : float
        Mean psi over the test frames.
    fit_s_per_frame : float
        Cost of the refit [s per training frame].
    validation_frame_ap : float
        The model's validation frame AP.
    validation_predict_s_per_frame : float
        Its prediction cost on validation trials [s per frame], used when the grid lacks the spec.

    Returns
    -------
    dict
    """
    row = next(
        (r for r in grid if (r["family"], r["history_s"], r["k"]) == (spec.family, spec.history_s, spec.k)), None
    )
    return {
        "psi_avg": psi_avg,
        "fit_s_per_frame": fit_s_per_frame,
        "predict_s_per_frame": row["predict_s_per_frame"] if row else validation_predict_s_per_frame,
        "history_s": spec.history_s,
        "k": spec.k,
        "validation_frame_ap": validation_frame_ap,
    }


def results_table(
    block: dict[str, Any],
    best: str,
    chosen: dict[str, ModelSpec],
    grid: list[dict[str, Any]],
    reliability: dict[str, list[list[float]]],
    rule: Any,
    target: str,
    seed: int,
    n_trials: int,
    split_sizes: dict[str, int],
    n_fit_frames: int,
) -> dict[str, Any]:
    """The content of ``sensor_models.json``.

    Parameters
    ----------
    block : dict
        The driver-evidence block of the test trials (methods with their summaries added).
    best : str
        The behaviour family with the best validation frame AP.
    chosen : dict of str to ModelSpec
        Every model scored, by name.
    grid : list of dict
        The validation grid table.
    reliability : dict of str to list
        Reliability counts on validation trials per model, (3, bins) as nested lists.
    rule : object
        What a calibration negative was for the warning thresholds (``"trials"`` or ``"frames"``,
        :func:`~pasmap.evaluation.driver_evidence.threshold_rule` of the out-of-fold records).
    target : str
        What the models learn.
    seed, n_trials : int
        Of the simulated study.
    split_sizes : dict of str to int
        Trials of ``"train"``, ``"validation"`` and ``"test"``.
    n_fit_frames : int
        Training frames every model is fitted on.

    Returns
    -------
    dict
    """
    return {
        "driver_evidence": block,
        "best": best,
        "selection": {
            "criterion": "validation frame AP (mean over seeds)",
            "chosen": {n: {"history_s": s.history_s, "k": s.k, "seed": s.seed} for n, s in chosen.items()},
        },
        "grid": grid,
        "reliability_validation": reliability,
        "warning_threshold_rule": rule,
        "target": target,
        "seed": seed,
        "n_trials": n_trials,
        "n_train_trials": split_sizes["train"],
        "n_validation_trials": split_sizes["validation"],
        "n_test_trials": split_sizes["test"],
        "n_fit_frames": int(n_fit_frames),
    }


def _test_false_warnings(method: dict[str, Any], target: float) -> str:
    low, high = method["false_warning_share_ci95"]
    return f"{method['false_warning_share']:.2f} [{low:.2f}, {high:.2f}] / {target:.2f}"


def _calibration_markdown(calibration: dict[str, Any], block: dict[str, Any], target: float) -> str:
    """The warning-threshold table: what each threshold promised out of fold, what the test gave."""
    unit = "trials" if calibration["negatives"] == "trials" else "frames"
    text = (
        f"\n## Warning thresholds (out of fold: {calibration['n_calibration_trials']} training and validation "
        f"trials, {calibration['n_folds_used']} folds by trial within subject; negatives: {unit} without a "
        f"hidden pedestrian; one-sided {calibration['confidence']:.0%} Clopper-Pearson bound)\n\n"
    )
    rows = [
        [
            name,
            f"{c['threshold']:.4f}",
            f"{c['n_warned']} / {c['n_negatives']}",
            f"{c['out_of_fold_false_warning_share']:.2f}",
            f"{c['upper_bound']:.2f}",
            "yes" if c["bound_met"] else "no",
            _test_false_warnings(block["methods"][name], target),
        ]
        for name, c in calibration["methods"].items()
    ]
    return text + markdown_table(
        [
            "Model",
            "threshold",
            "out-of-fold warned / negatives",
            "out-of-fold share",
            "upper bound",
            f"bound <= {target:.2f}",
            "test false warnings [95% CI] / target",
        ],
        rows,
    )


def sensor_models_markdown(table: dict[str, Any]) -> str:
    """The comparison as Markdown: metrics per model, the warning thresholds, paired differences, the grid.

    Parameters
    ----------
    table : dict
        The content of ``sensor_models.json``.

    Returns
    -------
    str
    """
    block = table["driver_evidence"]
    ref = block["reference"]
    calibration = block.get("warning_threshold_calibration")
    target = block["false_warning_target"]
    if calibration:
        how = (
            f"warning thresholds on out-of-fold scores of the training and validation trials "
            f"({calibration['n_folds_used']} folds by trial within subject, every model refitted per fold): the "
            f"lowest whose one-sided {calibration['confidence']:.0%} Clopper-Pearson bound of the false-warning "
            f"share is at most {target:.0%}"
        )
    else:
        how = "warning thresholds on validation trials"
    text = "# Driver sensor models: what the driver's behaviour adds\n\n"
    text += (
        f"Seed {table['seed']}, {table['n_trials']} trials ({table['n_train_trials']} train, "
        f"{table['n_validation_trials']} validation, {table['n_test_trials']} test). History and k chosen on "
        f"validation trials, {how}; best by validation frame AP: **{table['best']}**. "
        f"Reference: `{ref}` (where the car is, not how it moves). Models learn the "
        f"{'pedestrian layer' if table.get('target') == 'pedestrians' else 'occupancy by anything'} "
        "(`kmeans_paper`: occupancy, the paper's recipe).\n\n"
    )
    rows = []
    for name, m in block["methods"].items():
        rows.append(
            [
                name,
                f"{m['history_s']:g}",
                str(m["k"]),
                f"{m['pedestrian_cell_auroc']:.3f}",
                f"{m['pedestrian_cell_ap']:.3f}",
                f"{m['frame_auroc']:.3f}",
                f"{m['frame_ap']:.3f}",
                f"{m['lead_time_s_mean']:.2f}",
                f"{m['lead_time_s_median']:.2f}",
                f"{m['warned_before_lidar_share']:.2f}",
                _test_false_warnings(m, target),
                f"{m['psi_avg']:.3f}",
                f"{m['fit_s_per_frame'] * 1e3:.3f}",
                f"{m['predict_s_per_frame'] * 1e3:.3f}",
            ]
        )
    text += markdown_table(
        [
            "Model",
            "history [s]",
            "k",
            "ped-cell AUROC",
            "ped-cell AP",
            "frame AUROC",
            "frame AP",
            "lead mean [s]",
            "lead median [s]",
            "warned before lidar",
            "test false warnings [95% CI] / target",
            "psi avg",
            "fit [ms/frame]",
            "predict [ms/frame]",
        ],
        rows,
    )
    if calibration:
        text += _calibration_markdown(calibration, block, target)
    text += f"\n## Paired differences to `{ref}` over test trials (estimate [95% bootstrap interval])\n\n"
    prow = []
    for name, d in block["paired_vs_reference"].items():
        prow.append(
            [
                name,
                *[
                    f"{d[k][0]:+.3f} [{d[k][1]:+.3f}, {d[k][2]:+.3f}]"
                    for k in ("pedestrian_cell_ap", "frame_ap", "lead_time_s_mean")
                ],
            ]
        )
    text += markdown_table(["Model", "ped-cell AP", "frame AP", "mean lead [s]"], prow)
    text += "\n## Validation grid (selection)\n\n"
    grid = sorted(table["grid"], key=lambda r: (r["family"], r["history_s"], r["k"]))
    text += markdown_table(
        [
            "family",
            "history [s]",
            "k",
            "val frame AP",
            "val ped-cell AP",
            "val psi avg",
            "fit [ms/frame]",
            "predict [ms/frame]",
        ],
        [
            [
                r["family"],
                f"{r['history_s']:g}",
                str(r["k"]),
                f"{r['validation_frame_ap']:.3f}",
                f"{r['validation_pedestrian_cell_ap']:.3f}",
                f"{r['validation_psi_avg']:.3f}",
                f"{r['fit_s_per_frame'] * 1e3:.3f}",
                f"{r['predict_s_per_frame'] * 1e3:.3f}",
            ]
            for r in grid
        ],
    )
    return text
