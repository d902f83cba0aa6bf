"""Markdown of a ``driver_evidence`` block (shared by the occupancy, DUT and sensor-model reports)."""

from __future__ import annotations

from typing import Any

from pasmap.experiments.io import markdown_table

__all__ = ["driver_evidence_markdown"]


def _fmt(value: float | None, digits: int = 3) -> str:
    """A number, or "n/a" for NaN (None once it went through JSON)."""
    return "n/a" if value is None or value != value else f"{value:.{digits}f}"  # NaN != NaN


def _interval(values: list[float], digits: int = 3) -> str:
    estimate, low, high = values
    if estimate is None or estimate != estimate:
        return "n/a"
    return f"{estimate:+.{digits}f} [{_fmt(low, digits)}, {_fmt(high, digits)}]"


VALIDATION_NOTE = (
    "Warning thresholds are fixed on out-of-fold scores of the training and validation trials: the lowest threshold "
    "whose one-sided 95% Clopper-Pearson upper bound of the calibration false-warning share is within the target."
)
#: Rules and ceilings, listed after the methods.
_LAST = ("rule_speed_drop", "rule_mean_decel_1s", "driver_reaction_oracle", "always_warn")


def _share(m: dict[str, Any], target: float | None) -> str:
    """The test false-warning share, its 95% Clopper-Pearson interval and the target."""
    share = m.get("false_warning_share", m.get("false_warning_trial_share"))
    if share is None or share != share:
        return "n/a"
    low, high = m.get("false_warning_share_ci95", [None, None])
    text = f"{share:.2f} [{_fmt(low, 2)}, {_fmt(high, 2)}]"
    return text + (f" / {target:.2f}" if target is not None else "")


def _order(names: list[str]) -> list[str]:
    return [n for n in names if n not in _LAST] + [n for n in _LAST if n in names]


def driver_evidence_markdown(
    block: dict[str, Any], title: str = "What the driver tells us", note: str = VALIDATION_NOTE
) -> str:
    """Two tables: every method's driver-evidence scores, and paired differences to the reference.

    ``note`` says how the warning thresholds were fixed. Rules and ceilings come last.
    """
    target = block.get("false_warning_target")
    rows = []
    for name in _order(list(block["methods"])):
        m = block["methods"][name]
        rows.append([
            name + (" (reference)" if name == block["reference"] else ""),
            _fmt(m["pedestrian_cell_auroc"]), _fmt(m["pedestrian_cell_ap"]), _fmt(m["frame_auroc"]),
            _fmt(m["frame_ap"]), _fmt(m["lead_time_s_mean"], 2), _fmt(m["lead_time_s_median"], 2),
            _fmt(m.get("lead_time_s_mean_not_seen_before_hidden"), 2), _fmt(m.get("lead_share_of_oracle"), 2),
            _fmt(m["warned_before_lidar_share"], 2), _share(m, target), _fmt(m["warning_threshold"], 3),
        ])  # fmt: skip
    unit = "frames" if block.get("false_warning_rule") == "frames" else "trials"
    text = f"## {title}\n\n"
    text += markdown_table(
        [
            "Method",
            "ped.-cell AUROC",
            "ped.-cell AP",
            "frame AUROC",
            "frame AP",
            "lead mean [s]",
            "lead median [s]",
            "lead mean, not seen before hidden [s]",
            "lead share of oracle",
            "warned before lidar",
            f"false-warning {unit} [95% CI] / target",
            "warning threshold",
        ],
        rows,
    )
    text += (
        f"\n{block['n_test_trials']} test trials: {block['n_trials_with_hidden_pedestrian']} with a pedestrian hidden "
        f"in a pedestrian cell, {block['n_trials_without']} without; {block['n_lead_time_trials']} trials whose "
        f"pedestrian is hidden and later seen by the lidar give a lead time "
        f"({block.get('n_lead_time_trials_seen_before_hidden', 0)} of them seen by the lidar before they were hidden: "
        "their lead is to a re-sighting). Rules and ceilings have no map (no pedestrian-cell scores); "
        "`always_warn` warns at every step with a pedestrian cell"
        + (
            ", `driver_reaction_oracle` from the step the observed driver's trajectory departs from the same trial "
            "without the pedestrian"
            if "driver_reaction_oracle" in block["methods"]
            else ""
        )
        + f". {note}\n"
    )
    paired = [
        [name, _interval(d["pedestrian_cell_ap"]), _interval(d["frame_ap"]), _interval(d["lead_time_s_mean"], 2)]
        for name, d in ((n, block["paired_vs_reference"][n]) for n in _order(list(block["paired_vs_reference"])))
    ]
    text += f"\n### Paired differences to the reference ({block['reference']}), 95% bootstrap intervals over test trials\n\n"
    text += markdown_table(["Method", "ped.-cell AP", "frame AP", "mean lead [s]"], paired)
    versus_rule = block.get("paired_vs_best_rule")
    if versus_rule:
        text += (
            f"\nAgainst the stronger rule on these trials ({versus_rule['rule']}, by mean lead), same intervals:\n\n"
        )
        text += markdown_table(
            ["Method", "frame AP", "mean lead [s]"],
            [
                [name, _interval(d["frame_ap"]), _interval(d["lead_time_s_mean"], 2)]
                for name, d in versus_rule["methods"].items()
            ],
        )
    extra = block.get("paired_vs_pedestrian_layer_reference")
    if extra:
        text += "\nThe pedestrian layer against its own distance-only reference (same intervals):\n\n"
        text += markdown_table(
            ["Method", "ped.-cell AP", "frame AP", "mean lead [s]"],
            [
                [
                    name,
                    _interval(d["pedestrian_cell_ap"]),
                    _interval(d["frame_ap"]),
                    _interval(d["lead_time_s_mean"], 2),
                ]
                for name, d in extra.items()
            ],
        )
    return text
