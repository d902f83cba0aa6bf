"""The Markdown of ``pasmap reproduce online``, from the result table alone."""

from __future__ import annotations

from typing import Any

from pasmap.experiments.evidence_report import driver_evidence_markdown

__all__ = ["online_markdown", "summary_lines"]


def online_markdown(table: dict[str, Any]) -> str:
    """``online.md``: whether scenes had several drivers, then the driver-evidence tables.

    Parameters
    ----------
    table : dict
        The content of ``online.json``.

    Returns
    -------
    str
        The Markdown text.
    """
    several, most_drivers = table["several_drivers_in_scenes"], table["most_drivers_in_a_frame"]
    note = (
        f"Scenes with several human-driven cars: {'yes' if several else 'no (the simulator offers no traffic here)'}; "
        f"at most {most_drivers} cars acted as sensors in one frame.\n"
    )
    return (
        "# Online mapper: one shot vs memory, one driver vs several, log-odds sum vs Dempster-Shafer\n\n"
        + note
        + "\n"
        + driver_evidence_markdown(table["driver_evidence"], "Driver evidence of the online variants")
        + "\n"
    )


def summary_lines(table: dict[str, Any]) -> list[str]:
    """One line per method (frame AP, mean warning lead), as the command prints them.

    Parameters
    ----------
    table : dict
        The content of ``online.json``.

    Returns
    -------
    list of str
        The lines, in the table's method order.
    """
    return [
        f"{name:40s} frame AP {m['frame_ap']:.3f}  lead mean {m['lead_time_s_mean']:.2f} s"
        for name, m in table["driver_evidence"]["methods"].items()
    ]
