"""Figures of ``pasmap reproduce sensor-models``: differences to the reference, reliability. Headless (Agg).

Both figures are drawn from ``sensor_models.json`` alone (:func:`redraw`), by the run and by
``pasmap plot sensor-models``. The JSON keeps its keys sorted; the figures list the models in the
order the study scores them (the families of :data:`pasmap.variants.FAMILIES`, then the paper's
recipe).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from pasmap.errors import PasmapError  # noqa: E402
from pasmap.variants import FAMILIES, PAPER  # noqa: E402

__all__ = ["FIGURES", "RESULTS", "redraw", "write_figures"]

#: The results file every figure is drawn from.
RESULTS = "sensor_models.json"
#: The figures, in the order they are written.
FIGURES = ("fig_sensor_models.png", "fig_sensor_models_reliability.png")
#: Entries of the results file the figures read.
_NEEDED = ("driver_evidence", "best", "reliability_validation")
#: Where a model name goes in the figures: the study's order, unknown names last.
_ORDER = (*FAMILIES, PAPER)


def redraw(results_dir: Path, out_dir: Path) -> list[Path]:
    """Draw every figure of the study from ``results_dir``'s ``sensor_models.json`` into ``out_dir``.

    Parameters
    ----------
    results_dir : Path
        A results folder of ``pasmap reproduce sensor-models``.
    out_dir : Path
        Where the PNGs go (an existing folder; may be ``results_dir``).

    Returns
    -------
    list of Path
        The figures written.

    Raises
    ------
    PasmapError
        When ``sensor_models.json`` is missing, unreadable or lacks what the figures read.
    """
    path = Path(results_dir) / RESULTS
    try:
        table = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PasmapError(
            f"{path} is missing; 'pasmap reproduce sensor-models --out {results_dir}' writes it"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise PasmapError(f"{path}: cannot read the results ({error})") from None
    missing = [key for key in _NEEDED if not isinstance(table, dict) or key not in table]
    if missing:
        raise PasmapError(
            f"{path} lacks {', '.join(missing)}; is it a results file of 'pasmap reproduce sensor-models'?"
        )
    return write_figures(Path(out_dir), table)


def write_figures(out: Path, table: dict[str, Any]) -> list[Path]:
    """Write ``fig_sensor_models.png`` and ``fig_sensor_models_reliability.png`` into ``out``.

    Parameters
    ----------
    out : Path
        An existing folder.
    table : dict
        The content of ``sensor_models.json``.

    Returns
    -------
    list of Path
        The two figures.
    """
    paths = [out / name for name in FIGURES]
    _differences(paths[0], table)
    _reliability(paths[1], table)
    return paths


def _ordered(names: list[str]) -> list[str]:
    """Model names in the study's order (families, then the paper's recipe), others after by name."""
    return sorted(names, key=lambda n: (_ORDER.index(n), "") if n in _ORDER else (len(_ORDER), n))


def _run_note(table: dict[str, Any]) -> str:
    """Seed and trial counts of the run, for a caption ("" when the table lacks them)."""
    try:
        return (
            f"simulated study, seed {table['seed']}: {table['n_trials']} trials ({table['n_train_trials']} "
            f"training, {table['n_validation_trials']} validation, {table['n_test_trials']} test)"
        )
    except KeyError:
        return ""


def _differences(path: Path, table: dict[str, Any]) -> None:
    block = table["driver_evidence"]
    names = _ordered(list(block["paired_vs_reference"]))
    fig, axes = plt.subplots(1, 3, figsize=(12, 0.45 * len(names) + 2.2), layout="constrained", sharey=True)
    for ax, key, label in zip(
        axes,
        ("frame_ap", "lead_time_s_mean", "pedestrian_cell_ap"),
        ("frame AP", "mean warning lead [s]", "pedestrian-cell AP"),
        strict=True,
    ):
        values = np.array([block["paired_vs_reference"][n][key] for n in names], dtype=float)
        y = np.arange(len(names))
        err = np.abs(values[:, 1:] - values[:, :1]).T
        colours = ["tab:green" if n == table["best"] else "tab:blue" for n in names]
        ax.barh(y, values[:, 0], xerr=np.nan_to_num(err), color=colours, capsize=3)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_yticks(y, names)
        ax.set_xlabel(f"{label}:\nmethod minus {block['reference']}", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(5))
    note = _run_note(table)
    fig.suptitle(
        f"Sensor models on test trials: paired differences to {block['reference']}, 95% bootstrap "
        f"intervals (green: best on validation)" + (f"\n{note}" if note else ""),
        fontsize=9,
    )
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _reliability(path: Path, table: dict[str, Any]) -> None:
    fig, ax = plt.subplots(figsize=(5.6, 4.8))
    ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--")
    for name in _ordered(list(table["reliability_validation"])):
        count, positive, prob_sum = (np.asarray(r, dtype=float) for r in table["reliability_validation"][name])
        keep = count > 0
        ax.plot(prob_sum[keep] / count[keep], positive[keep] / count[keep], marker="o", ms=3, label=name)
    ax.set_xlabel("predicted p(occupied), pedestrian cells (binned)")
    ax.set_ylabel("observed share occupied")
    ax.set_xscale("symlog", linthresh=0.01)
    ax.set_yscale("symlog", linthresh=0.01)
    ax.legend(fontsize=7, loc="upper left")
    note = _run_note(table)
    ax.set_title(
        "Reliability on validation trials (dashed: perfect calibration; symlog axes)" + (f"\n{note}" if note else ""),
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
