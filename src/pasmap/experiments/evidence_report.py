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
    "Warning thresholds are fixed on validation trials (at most 10% of those without a hidden pedestrian warn)."
)


def driver_evidence_markdown(
    block: dict[str, Any], title: str = "What the driver tells us", note: str = VALIDATION_NOTE
) -> str:
    """Two tables: every method's driver-evidence scores, and paired differences to the reference.

    ``note`` says how the warning thresholds were fixed.
    """
    rows = []
    for name, m in block["methods"].items():
        rows.append([
            name + (" (reference)" if name == block["reference"] else ""),
            _fmt(m["pedestrian_cell_auroc"]), _fmt(m["pedestrian_cell_ap"]), _fmt(m["frame_auroc"]),
            _fmt(m["frame_ap"]), _fmt(m["lead_time_s_mean"], 2), _fmt(m["lead_time_s_median"], 2),
            _fmt(m["warned_before_lidar_share"], 2), _fmt(m["false_warning_trial_share"], 2),
            _fmt(m["warning_threshold"], 3),
        ])  # fmt: skip
    text = f"## {title}\n\n"
    text += markdown_table(
        ["Method", "ped.-cell AUROC", "ped.-cell AP", "frame AUROC", "frame AP", "lead mean [s]",
         "lead median [s]", "warned before lidar", "false-warning trials", "warning threshold"],
        rows,
    )
    text += (
        f"\n{block['n_test_trials']} test trials: {block['n_trials_with_hidden_pedestrian']} with a pedestrian hidden "
        f"in a pedestrian cell, {block['n_trials_without']} without; {block['n_lead_time_trials']} trials whose "
        f"pedestrian is hidden and later seen by the lidar give a lead time. {note}\n"
    )
    paired = [
        [name, _interval(d["pedestrian_cell_ap"]), _interval(d["frame_ap"]), _interval(d["lead_time_s_mean"], 2)]
        for name, d in block["paired_vs_reference"].items()
    ]
    text += f"\n### Paired differences to the reference ({block['reference']}), 95% bootstrap intervals over test trials\n\n"
    text += markdown_table(["Method", "ped.-cell AP", "frame AP", "mean lead [s]"], paired)
    extra = block.get("paired_vs_pedestrian_layer_reference")
    if extra:
        text += "\nThe pedestrian layer against its own distance-only reference (same intervals):\n\n"
        text += markdown_table(
            ["Method", "ped.-cell AP", "frame AP", "mean lead [s]"],
            [[name, _interval(d["pedestrian_cell_ap"]), _interval(d["frame_ap"]), _interval(d["lead_time_s_mean"], 2)]
             for name, d in extra.items()],
        )
    versus = block.get("paired_vs_pedestrian_layer")
    if versus:
        text += "\nThe model of the approach against the pedestrian layer of the window features (same intervals):\n\n"
        text += markdown_table(
            ["Method", "ped.-cell AP", "frame AP", "mean lead [s]"],
            [[name, _interval(d["pedestrian_cell_ap"]), _interval(d["frame_ap"]), _interval(d["lead_time_s_mean"], 2)]
             for name, d in versus.items()],
        )
    return text
