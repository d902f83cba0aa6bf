"""The driving study's figure, drawn from its saved results (``driving.json``) only.

``fig_safety_efficiency.png``: time lost against near-miss rate per policy as tau varies.
:func:`redraw` is what ``pasmap plot driving`` and the study's run both call.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pasmap.errors import PasmapError

__all__ = ["FIGURES", "RESULTS", "redraw", "write_safety_efficiency"]

#: The results file every figure is drawn from.
RESULTS = "driving.json"
#: The figures :func:`redraw` writes.
FIGURES = ("fig_safety_efficiency.png",)

_STYLE = {
    "oracle": ("black", "*"),
    "ignore_occlusions": ("tab:red", "X"),
    "phantom": ("tab:gray", "s"),
    "map_prior": ("tab:blue", "o"),
    "people_as_sensors": ("tab:green", "o"),
    "best": ("tab:purple", "^"),
}


def write_safety_efficiency(path: Path, table: dict[str, Any]) -> Path:
    """One curve per map policy over tau (labelled), one point per fixed policy; the chosen tau ringed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.8), dpi=120)
    curves = table["curves_test"]
    for policy in [p for p in _STYLE if p in curves] + [p for p in curves if p not in _STYLE]:
        points = curves[policy]
        colour, marker = _STYLE.get(policy, ("tab:orange", "o"))
        xs = [100.0 * p["near_miss_rate"] for p in points]
        ys = [p["time_lost_s_mean"] for p in points]
        label = policy if policy != "best" else f"best ({table['best_model']['chosen']})"
        ax.plot(
            xs,
            ys,
            marker=marker,
            color=colour,
            label=label,
            lw=1.2,
            ms=6,
            alpha=0.85,
            ls="-" if len(points) > 1 else "none",
        )
        for p, x, y in zip(points, xs, ys, strict=True):
            if len(points) > 1:
                ax.annotate(
                    f"{p['tau']:g}", (x, y), textcoords="offset points", xytext=(4, 3), fontsize=7, color=colour
                )
            if p["chosen"]:
                ax.plot([x], [y], marker="o", ms=13, mfc="none", mec=colour, lw=1.5)
            if p["collision_rate"] > 0:
                ax.annotate(
                    f"{100 * p['collision_rate']:.0f}% coll.",
                    (x, y),
                    textcoords="offset points",
                    xytext=(4, -10),
                    fontsize=7,
                    color="tab:red",
                )
    highest = max((100.0 * p["near_miss_rate"] for pts in table["curves_test"].values() for p in pts), default=0.0)
    ax.set_xlim(-0.5, max(5.0, 1.15 * highest))
    ax.set_xlabel("near-miss rate on test trials [%]")
    ax.set_ylabel("mean time lost against the oracle [s]")
    ax.set_title(
        f"Safety against efficiency as tau varies (seed {table['seed']}, {table['n_test_trials']} test trials;\n"
        "numbers: tau; ringed: tau chosen on validation)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def redraw(results_dir: Path, out_dir: Path) -> list[Path]:
    """Draw every figure of ``pasmap reproduce driving`` from ``results_dir/driving.json`` into ``out_dir``.

    Parameters
    ----------
    results_dir : Path
        The folder a ``pasmap reproduce driving`` run wrote.
    out_dir : Path
        An existing folder the PNGs are written to (may be ``results_dir``).

    Returns
    -------
    list of Path
        The figures written.

    Raises
    ------
    PasmapError
        When ``driving.json`` is missing or not JSON.
    """
    path = Path(results_dir) / RESULTS
    if not path.is_file():
        raise PasmapError(f"{path} is missing; `pasmap reproduce driving --out {results_dir}` writes it")
    try:
        table = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as error:
        raise PasmapError(f"{path} cannot be read as JSON: {error}") from error
    return [write_safety_efficiency(Path(out_dir) / FIGURES[0], table)]
