"""Figures of ``pasmap reproduce occupancy`` (paper Figs. 4-6, lead time, simulator), from saved results only.

Every figure is drawn from the files the run wrote (``figure_data.json`` and ``figure_data.npz``,
:mod:`pasmap.experiments.occupancy.figure_data`): :func:`redraw` draws them all, both at the end
of a run and for ``pasmap plot occupancy --from DIR``. Headless (Agg).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors  # noqa: E402
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from pasmap.experiments import sim_figures  # noqa: E402
from pasmap.experiments.occupancy import figure_data  # noqa: E402
from pasmap.experiments.settled_steps import SettledRule  # noqa: E402

__all__ = [
    "FIGURES",
    "actionlet_tick_labels",
    "draw_map_panel",
    "fig4_figure",
    "fig5_figure",
    "fig6_figure",
    "lead_time_figure",
    "redraw",
]

#: Every PNG of the study, in the order drawn.
FIGURES = figure_data.FIGURES
COLOURS = {"ego": "tab:orange", "driver": "tab:blue", "pedestrian": "tab:red"}
#: Okabe-Ito colours (readable with every common colour-vision deficiency) for Fig. 6's methods.
METHOD_STYLES = {
    "standard_grid": ("Standard grid", "#000000", "-"),
    "people_as_sensors": ("People as sensors (paper recipe)", "#0072B2", "-"),
    "people_as_sensors_calibrated": ("People as sensors, calibrated prior, hidden cells only", "#D55E00", "--"),
}


def redraw(results_dir: Path, out_dir: Path, names: tuple[str, ...] = FIGURES) -> list[Path]:
    """Draw the figures ``names`` (every figure of the study by default) from the figure data
    saved in ``results_dir`` into ``out_dir``; returns their paths, in the order of ``names``.

    Raises
    ------
    PasmapError
        When ``results_dir`` lacks the figure data (:func:`figure_data.load`).
    ValueError
        On a name not in :data:`FIGURES`.
    """
    unknown = sorted(set(names) - set(FIGURES))
    if unknown:
        raise ValueError(f"unknown figures {unknown}; the study draws {list(FIGURES)}")
    data = figure_data.load(results_dir)
    out = Path(out_dir)
    note, study_note = data["note"], data["study_note"]
    draw = {
        "fig6_similarity_over_time.png": lambda path: _save(fig6_figure(data["fig6"], note), path),
        "fig5_examples.png": lambda path: _save(fig5_figure(data["fig5"], note), path),
        "fig4_driver_model.png": lambda path: _save(fig4_figure(data["fig4"], note), path),
        "sim_speed_profiles.png": lambda path: sim_figures.draw_speed_profiles(
            data["sim_speed_profiles"], path, note=study_note
        ),
        "sim_peak_deceleration.png": lambda path: sim_figures.draw_peak_deceleration(
            data["sim_peak_deceleration"], path, note=study_note
        ),
        "fig_lead_time.png": lambda path: _save(lead_time_figure(data["lead_time"], note), path),
    }
    paths = [out / name for name in names]
    for name, path in zip(names, paths, strict=True):
        draw[name](path)
    return paths


def _save(fig: Any, path: Path) -> None:
    fig.savefig(path, dpi=110)
    plt.close(fig)


def draw_map_panel(ax: Any, scene: dict[str, Any], probability: np.ndarray, title: str) -> Any:
    """Occupancy probabilities over the driver-frame grid in world coordinates, with the agents.

    ``scene``: one example's cell corners, obstacles, cars, pedestrians and crosswalk
    (:func:`figure_data.fig5_data`).
    """
    gx, gy = scene["corners_x_m"], scene["corners_y_m"]
    mesh = ax.pcolormesh(gx, gy, probability, cmap="Greys", vmin=0.0, vmax=1.0, shading="flat")
    for corners in scene["obstacles_xy_m"]:
        # Outlines only: the map underneath must stay readable.
        ax.add_patch(
            Polygon(
                corners,
                closed=True,
                facecolor="none",
                edgecolor="tab:green",
                lw=1.5,
                label="static obstacles (shelter, buildings), outline",
            )
        )
    for corners, key in ((scene["ego_xy_m"], "ego"), (scene["driver_xy_m"], "driver")):
        if corners is not None:
            ax.add_patch(
                Polygon(
                    corners,
                    closed=True,
                    color=COLOURS[key],
                    alpha=0.9,
                    label="ego" if key == "ego" else "observed driver",
                )
            )
    for xy, width in zip(scene["pedestrians_xy_m"], scene["pedestrians_width_m"], strict=True):
        ax.add_patch(Circle(xy, width / 2, color=COLOURS["pedestrian"], label="pedestrian"))
    heading = scene["crosswalk_heading_rad"]
    normal = np.array([np.cos(heading), np.sin(heading)])
    centre = scene["crosswalk_centre_xy_m"]
    ax.plot(
        *np.stack([centre - 8 * normal, centre + 8 * normal]).T,
        color="gold",
        lw=1,
        ls="--",
        label="crosswalk centre line",
    )
    ax.set_aspect("equal")
    pad = 3.0
    ego_x = scene["ego_x_m"]
    ax.set_xlim(min(gx.min(), ego_x - 4 if ego_x is not None else gx.min()) - pad, gx.max() + pad)
    ax.set_ylim(gy.min() - pad, gy.max() + pad)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return mesh


def fig5_figure(data: dict[str, Any], note: str = "") -> Any:
    """Fig. 5 (standard grid, people as sensors, calibrated, truth per example) as a Figure."""
    examples = data["examples"]
    n = max(len(examples), 1)
    n_cols = 4 if data["has_calibrated"] else 3
    fig, axes = plt.subplots(
        n, n_cols, figsize=(4.1 * n_cols + 1.0, 2.5 * n + 1.6), squeeze=False, layout="constrained"
    )
    mesh = None
    for row, example in enumerate(examples):
        scene = example["scene"]
        label = (
            f"{example['episode_id']}, t = {example['time_s']:.2f} s: {example['title']}\n"
            f"tracked v = {example['tracked_speed_mps']:.1f} m/s, a = {example['tracked_accel_mps2']:+.1f} m/s$^2$ "
            f"(true {example['true_speed_mps']:.1f}, {example['true_accel_mps2']:+.1f})"
        )
        draw_map_panel(axes[row, 0], scene, example["standard_grid"], f"Standard grid (ego lidar)\n{label}")
        mesh = draw_map_panel(axes[row, 1], scene, example["people_as_sensors"], "People as sensors (paper recipe)")
        if data["has_calibrated"]:
            draw_map_panel(axes[row, 2], scene, example["calibrated"], "People as sensors, calibrated prior")
        draw_map_panel(axes[row, n_cols - 1], scene, example["truth"], "Ground truth")
    if not examples:
        axes[0, 0].text(
            0.5, 0.5, "no settled test step with a hidden pedestrian", ha="center", transform=axes[0, 0].transAxes
        )
    handles, labels = axes[0, 0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    fig.legend(unique.values(), unique.keys(), loc="outside lower center", ncol=5, fontsize=8)
    if mesh is not None:
        fig.colorbar(mesh, ax=axes, shrink=0.8, pad=0.01, label="p(occupied)")
    caption = "\n".join(x for x in (note, SettledRule().describe()) if x)
    fig.suptitle("Fig. 5: standard grid vs people as sensors (darker = more likely occupied)\n" + caption, fontsize=10)
    return fig


def actionlet_tick_labels(centroids: np.ndarray, n_samples: int) -> list[str]:
    """One label per actionlet centroid row: its rank, distance [m], speed [m/s], acceleration [m/s^2].

    The rank (1, 2, ... in the given order) makes every label distinct even where two centroids
    round to the same numbers. ``centroids`` rows are ``[distance, speeds..., accelerations...]``
    with ``n_samples`` speeds; the speed shown is the latest sample, as is the acceleration.
    """
    rows = np.asarray(centroids, dtype=float)
    k = rows.shape[0]
    if k <= 8:
        return [f"#{i + 1}\n{c[0]:.0f} m\n{c[n_samples]:.1f} m/s\n{c[-1]:+.1f} m/s²" for i, c in enumerate(rows)]
    return [f"#{i + 1}: {c[0]:.0f} m, {c[n_samples]:.1f} m/s, {c[-1]:+.1f}" for i, c in enumerate(rows)]


def fig4_figure(data: dict[str, Any], note: str = "") -> Any:
    """Fig. 4 (an example's ground-truth grid and p(a | m) at one of its cells) as a Figure."""
    fig, (ax_grid, ax_bar) = plt.subplots(
        1, 2, figsize=(14, 6.2), gridspec_kw={"width_ratios": [1.1, 1]}, layout="constrained"
    )
    example = data["example"]
    k = data["k"]
    centroids = data["centroids"]
    n_samples = (centroids.shape[1] - 1) // 2
    if example is not None:
        palette = matplotlib.colors.ListedColormap(["white", "#7f7f7f", "black"])
        ax_grid.imshow(example["kinds"], origin="lower", cmap=palette, vmin=-0.5, vmax=2.5, extent=example["extent_m"])
        cell = tuple(example["cell"])
        x, y = example["cell_xy_m"]
        res = example["resolution_m"]
        ax_grid.add_patch(plt.Rectangle((x - res / 2, y - res / 2), res, res, fill=False, edgecolor="tab:red", lw=2.5))
        ax_grid.legend(
            handles=[
                matplotlib.patches.Patch(facecolor="white", edgecolor="0.6", label="free"),
                matplotlib.patches.Patch(facecolor="#7f7f7f", label="occupied: shelter or building"),
                matplotlib.patches.Patch(facecolor="black", label="occupied: pedestrian"),
                matplotlib.patches.Patch(
                    facecolor="none", edgecolor="tab:red", lw=2, label=f"cell {cell} (row, col), right panel"
                ),
            ],
            loc="upper center",
            bbox_to_anchor=(0.5, -0.14),
            ncols=2,
            fontsize=9,
            frameon=False,
        )
        ax_grid.set_title(
            f"Ground-truth grid ahead of the observed driver (1 m cells)\nt = {example['time_s']:.2f} s "
            f"of {example['episode_id']}",
            fontsize=12,
        )
        ax_grid.set_xlabel("ahead of the driver's centre, x [m]", fontsize=11)
        ax_grid.set_ylabel("left of the driver, y [m]", fontsize=11)
        ax_grid.tick_params(labelsize=10)
        lik = example["likelihood"]
        order = np.argsort(centroids[:, 0])
        xs = np.arange(k)
        ax_bar.bar(xs - 0.2, lik[1, order], 0.4, label="p(a | cell occupied)", color="tab:red")
        ax_bar.bar(xs + 0.2, lik[0, order], 0.4, label="p(a | cell free)", color="tab:gray")
        labels = actionlet_tick_labels(centroids[order], n_samples)
        if k <= 8:
            ax_bar.set_xticks(xs, labels, fontsize=10 if k <= 6 else 9)
        else:  # one rotated line each: every actionlet keeps its own, distinct label
            ax_bar.set_xticks(xs, labels, fontsize=8 if k <= 20 else 7, rotation=90)
        ax_bar.set_xlabel(
            "actionlet a: #rank by distance, then its centroid's distance to the crosswalk [m],\n"
            "latest speed [m/s] and acceleration [m/s²]",
            fontsize=10,
        )
        ax_bar.set_xlim(-0.7, k - 0.3)
        ax_bar.tick_params(axis="y", labelsize=10)
        ax_bar.set_ylabel("probability", fontsize=11)
        ax_bar.set_title(
            f"Driver sensor model p(a | m) at cell {cell}\n{k} actionlets, sorted by distance to the crosswalk",
            fontsize=12,
        )
        ax_bar.legend(fontsize=10)
    fig.suptitle(
        "Fig. 4: an occupancy grid and the action distribution it gives" + (f"\n{note}" if note else ""), fontsize=12
    )
    return fig


def fig6_figure(data: dict[str, Any], note: str = "") -> Any:
    """Fig. 6: psi over normalised time, all methods (left) and the people-as-sensors curves alone (right).

    The standard grid peaks an order of magnitude above the others, so on one linear axis the
    others would lie flat on zero; the right panel has their own scale.
    """
    fig, (ax_all, ax_pas) = plt.subplots(1, 2, figsize=(13, 4.6), layout="constrained")
    for name, (label, colour, style) in METHOD_STYLES.items():
        if name not in data["curves"]:
            continue
        curve = data["curves"][name]
        centres, mean, sem = curve["centres"], curve["mean"], curve["sem"]
        for ax in (ax_all, ax_pas) if name != "standard_grid" else (ax_all,):
            ax.plot(centres, mean, style, color=colour, label=label, lw=1.8)
            ax.fill_between(centres, mean - sem, mean + sem, color=colour, alpha=0.2)
    for ax in (ax_all, ax_pas):
        ax.set_xlabel("normalised trial time t / T", fontsize=11)
        ax.set_ylabel("image similarity psi (lower is better)", fontsize=11)
        ax.set_ylim(bottom=0)
        ax.tick_params(labelsize=10)
        ax.grid(alpha=0.3)
    ax_all.set_title("All methods", fontsize=12)
    ax_pas.set_title("People as sensors only (own scale)", fontsize=12)
    ax_all.legend(fontsize=9, loc="upper left")
    fig.suptitle(
        f"Fig. 6: psi over time, mean ± standard error over {data['n_trials']} test trials"
        + (f"\n{note}" if note else ""),
        fontsize=12,
    )
    return fig


#: Short labels of the methods in the driver-evidence figures.
EVIDENCE_LABELS = {
    "standard_grid": "standard grid",
    "people_as_sensors": "paper recipe",
    "people_as_sensors_hidden_only": "paper recipe, hidden cells only",
    "people_as_sensors_calibrated": "calibrated (all features)",
    "people_as_sensors_distance_only": "paper recipe, distance only",
    "people_as_sensors_calibrated_distance_only": "calibrated, distance only (reference)",
    "pedestrian_layer_calibrated": "pedestrian layer, calibrated",
    "pedestrian_layer_calibrated_distance_only": "pedestrian layer, distance only",
}


def _sqrt_axis(ax: Any) -> None:
    """A square-root false-warning axis: the operating region (<= 0.2) takes almost half the width."""
    ax.set_xscale("function", functions=(lambda x: np.sqrt(np.clip(x, 0.0, None)), lambda y: np.square(y)))
    ticks = [0.0, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xlim(0.0, 1.0)


def lead_time_figure(data: dict[str, Any], note: str = "") -> Any:
    """Mean warning lead time against the share of trials without a hidden pedestrian that warn.

    Small multiples: one panel per method (its curve over thresholds in colour, every other
    method in light grey behind it, so no line hides another), the point at the warning threshold
    fixed before the test trials marked, on a square-root false-warning axis so the operating
    region (at most 0.2) is not squeezed. ``data``: :func:`figure_data.lead_time_data`.
    """
    methods = data["methods"]
    max_false_share = data["max_false_share"]
    curves = {
        m: (c["false_share"], c["lead_s"], float(c["at_threshold"][0]), float(c["at_threshold"][1]))
        for m, c in data["curves"].items()
    }
    n = len(methods)
    n_cols = min(4, n)
    n_rows = int(np.ceil(n / n_cols))
    fig, axes = plt.subplots(
        n_rows,
        n_cols,
        figsize=(3.3 * n_cols + 0.6, 2.7 * n_rows + 1.3),
        sharex=True,
        sharey=True,
        squeeze=False,
        layout="constrained",
    )
    colours = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#882255"]
    top = max([float(np.nanmax(c[1])) for c in curves.values() if np.isfinite(c[1]).any()] + [0.1])
    for index, method in enumerate(methods):
        ax = axes.flat[index]
        for other, (false, lead, _, _) in curves.items():
            if other != method:
                ax.plot(false, lead, color="0.82", lw=0.9, drawstyle="steps-post", zorder=1)
        false, lead, at_false, at = curves[method]
        colour = colours[index % len(colours)]
        ax.plot(false, lead, color=colour, lw=2.0, drawstyle="steps-post", zorder=3)
        ax.plot([at_false], [at], "o", color=colour, mec="black", ms=7, zorder=4)
        ax.text(
            0.03,
            0.96,
            f"at the warning threshold:\n{at:.2f} s lead, {at_false:.2f} false",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=8,
            zorder=5,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8},
        )
        ax.axvline(max_false_share, color="0.4", lw=0.9, ls=":", zorder=2)
        ax.set_title(EVIDENCE_LABELS.get(method, method), fontsize=9, color=colour)
        ax.grid(alpha=0.3)
        _sqrt_axis(ax)
        ax.set_ylim(-0.03 * top, 1.3 * top)  # headroom: the text box never covers a curve
        ax.tick_params(labelsize=8)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("false-warning share (sqrt scale)", fontsize=9)
    for ax in axes[:, 0]:
        ax.set_ylabel("mean lead before the lidar [s]", fontsize=9)
    n_negative, n_eligible = data["n_negative"], data["n_eligible"]
    fig.suptitle(
        "Warning lead time vs false warnings, one panel per method (grey: the other methods)\n"
        f"x: share of the {n_negative} test trials without a hidden pedestrian that warn; y: mean lead over the "
        f"{n_eligible} trials whose pedestrian is hidden, then seen by the lidar (0 when no warning before)\n"
        f"dot: warning threshold fixed on out-of-fold training and validation scores (target: at most {max_false_share:g} false, dotted line)"
        + (f"\n{note}" if note else ""),
        fontsize=9,
    )
    return fig
