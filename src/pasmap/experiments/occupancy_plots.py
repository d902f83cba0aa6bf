"""Figures of Case 1 (paper Figs. 4-6) for ``pasmap reproduce occupancy``. Headless (Agg)."""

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

from pasmap.actionlets import acceleration_mps2  # noqa: E402
from pasmap.evaluation import TrialScores, normalised_time_curve  # noqa: E402
from pasmap.experiments.settled_steps import SettledRule, settled_steps  # noqa: E402
from pasmap.geometry import world_from_body_points  # noqa: E402
from pasmap.imputation import PeopleAsSensors  # noqa: E402
from pasmap.lidar import CellState  # noqa: E402
from pasmap.pipeline import EpisodeFrames, map_episode  # noqa: E402
from pasmap.sensor_models.empirical import EmpiricalCellModel  # noqa: E402
from pasmap.trajectory import Episode  # noqa: E402

__all__ = [
    "draw_map_panel",
    "example_step",
    "fig4_figure",
    "lead_time_figure",
    "pick_example",
    "write_figures",
    "write_lead_time_figure",
]

COLOURS = {"ego": "tab:orange", "driver": "tab:blue", "pedestrian": "tab:red"}
#: Okabe-Ito colours (readable with every common colour-vision deficiency) for Fig. 6's methods.
METHOD_STYLES = {
    "standard_grid": ("Standard grid", "#000000", "-"),
    "people_as_sensors": ("People as sensors (paper recipe)", "#0072B2", "-"),
    "people_as_sensors_calibrated": ("People as sensors, calibrated prior, hidden cells only", "#D55E00", "--"),
}


def write_figures(
    out: Path,
    config: Any,
    model: PeopleAsSensors,
    episodes: list[Episode],
    split: dict[str, list[int]],
    results: list[Any],
    calibrated: PeopleAsSensors | None = None,
) -> None:
    """Write fig4, fig5, fig6 (and the simulator's speed profiles) into ``out``.

    ``model`` is the paper's recipe; ``calibrated``, if given, adds a column to Fig. 5.
    """
    note = run_note(config, split)
    _fig6(out / "fig6_similarity_over_time.png", results, note)
    test = [episodes[i] for i in split["test"]]
    examples = {}
    for title, responses, sign in (
        ("driver speeds up", ("speed_up", "ignore"), 1.0),
        ("driver slows down", ("yield", "slow"), -1.0),
    ):
        picked = pick_example(test, responses, config.mapping, sign)
        if picked is not None:
            examples[title] = picked
    _fig5(out / "fig5_examples.png", examples, model, config, calibrated, note)
    _fig4(out / "fig4_driver_model.png", examples, model, note)
    try:
        from pasmap.experiments import sim_figures
    except ImportError:  # pragma: no cover - the simulator figures are optional here
        return
    study = f"simulated study, seed {config.seed}: {config.n_trials} trials (all of them)"
    sim_figures.plot_speed_profiles(episodes, out / "sim_speed_profiles.png", note=study)
    sim_figures.plot_peak_deceleration(episodes, out / "sim_peak_deceleration.png", note=study)


def example_step(
    episode: Episode, frames: EpisodeFrames, accel_sign: float, window_s: float, rule: SettledRule | None = None
) -> tuple[float, int] | None:
    """The step of one trial that best shows the driver accelerating with sign ``accel_sign``.

    Only steps with a full window, a pedestrian hidden from the ego, a settled tracked window
    (:func:`pasmap.experiments.settled_steps.settled_steps`, checked against the true track) and a
    true and a tracked acceleration of the wanted sign qualify; among them the step where the weaker
    of the two is strongest wins (ties: the earliest). Returns ``(score, step)``, or None when no
    step qualifies.
    """
    pedestrian_cells = frames.truth & ~frames.vehicle_cells
    hidden_ped = (pedestrian_cells & (frames.cell_states == CellState.UNKNOWN)).sum(axis=(1, 2))
    settled = settled_steps(
        frames.time_s, frames.speed_mps, frames.accel_mps2, episode.observed.speed_mps, window_s, rule
    )
    true_accel = acceleration_mps2(frames.time_s, episode.observed.speed_mps)
    # Both the driver (true) and what the model reads (tracked) must show the action: the weaker counts.
    strength = np.minimum(accel_sign * true_accel, accel_sign * frames.features[:, -1])
    ok = frames.valid_step & settled & (hidden_ped > 0) & (strength > 0)
    score = np.where(ok, strength, -np.inf)
    step = int(np.argmax(score))
    return (float(score[step]), step) if np.isfinite(score[step]) else None


def run_note(config: Any, split: dict[str, list[int]]) -> str:
    """What a figure of this run shows: seed and trial counts (a caption line)."""
    return (
        f"simulated study, seed {config.seed}: {config.n_trials} trials ({len(split['train'])} training, "
        f"{len(split['validation'])} validation, {len(split['test'])} test); examples and curves from test trials"
    )


def pick_example(
    episodes: list[Episode],
    responses: tuple[str, ...],
    mapping: Any,
    accel_sign: float,
    max_candidates: int = 40,
    rule: SettledRule | None = None,
) -> tuple[Episode, EpisodeFrames, int] | None:
    """A trial whose driver responded as in ``responses``, at its :func:`example_step`.

    The first response with a qualifying trial wins; among its trials (at most ``max_candidates``
    tried) the highest :func:`example_step` score. Deterministic (ties: the earliest).
    """
    best: tuple[float, Episode, EpisodeFrames, int] | None = None
    tried = 0
    for wanted in responses:
        for episode in episodes:
            if episode.labels.get("driver_response") != wanted or not episode.pedestrians or tried >= max_candidates:
                continue
            tried += 1
            frames = map_episode(episode, mapping)
            found = example_step(episode, frames, accel_sign, mapping.window.window_s, rule)
            if found is not None and (best is None or found[0] > best[0]):
                best = (found[0], episode, frames, found[1])
        if best is not None:
            break
    return None if best is None else best[1:]


def _cell_corners_world(frames: EpisodeFrames, step: int) -> tuple[np.ndarray, np.ndarray]:
    x0, x1, y0, y1 = frames.geometry.extent_m
    rows, cols = frames.geometry.shape
    xs, ys = np.meshgrid(np.linspace(x0, x1, cols + 1), np.linspace(y0, y1, rows + 1))
    world = world_from_body_points(np.stack([xs, ys], -1), *frames.driver_pose[step])
    return world[..., 0], world[..., 1]


def draw_map_panel(
    ax: Any, episode: Episode, frames: EpisodeFrames, step: int, probability: np.ndarray, title: str
) -> Any:
    """Occupancy probabilities over the driver-frame grid in world coordinates, with the agents."""
    gx, gy = _cell_corners_world(frames, step)
    mesh = ax.pcolormesh(gx, gy, probability, cmap="Greys", vmin=0.0, vmax=1.0, shading="flat")
    cw = episode.crosswalk
    for rect in episode.static_obstacles:
        # Outlines only: the map underneath must stay readable.
        ax.add_patch(
            Polygon(
                rect.corners_xy_m(),
                closed=True,
                facecolor="none",
                edgecolor="tab:green",
                lw=1.5,
                label="static obstacles (shelter, buildings), outline",
            )
        )
    for track, key in ((episode.ego, "ego"), (episode.observed, "driver")):
        if track is not None:
            ax.add_patch(
                Polygon(
                    track.footprint(step).corners_xy_m(),
                    closed=True,
                    color=COLOURS[key],
                    alpha=0.9,
                    label="ego" if key == "ego" else "observed driver",
                )
            )
    for ped in episode.pedestrians:
        if ped.present[step]:
            ax.add_patch(Circle(ped.xy_m[step], ped.width_m / 2, color=COLOURS["pedestrian"], label="pedestrian"))
    normal = np.array([np.cos(cw.line_heading_rad), np.sin(cw.line_heading_rad)])
    centre = np.asarray(cw.center_xy_m)
    ax.plot(
        *np.stack([centre - 8 * normal, centre + 8 * normal]).T,
        color="gold",
        lw=1,
        ls="--",
        label="crosswalk centre line",
    )
    ax.set_aspect("equal")
    pad = 3.0
    ax.set_xlim(
        min(gx.min(), episode.ego.xy_m[step, 0] - 4 if episode.ego is not None else gx.min()) - pad, gx.max() + pad
    )
    ax.set_ylim(gy.min() - pad, gy.max() + pad)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return mesh


def _fig5(
    path: Path,
    examples: dict[str, tuple[Episode, EpisodeFrames, int]],
    model: PeopleAsSensors,
    config: Any,
    calibrated: PeopleAsSensors | None = None,
    note: str = "",
) -> None:
    ism = config.mapping.inverse_sensor_model
    n = max(len(examples), 1)
    n_cols = 3 if calibrated is None else 4
    fig, axes = plt.subplots(
        n, n_cols, figsize=(4.1 * n_cols + 1.0, 2.5 * n + 1.6), squeeze=False, layout="constrained"
    )
    mesh = None
    for row, (title, (episode, frames, step)) in enumerate(examples.items()):
        standard = frames.standard_grid(ism)[step]
        posterior = model.posterior(frames.features[step : step + 1], frames.cell_states[step : step + 1], ism)[0]
        true_accel = acceleration_mps2(frames.time_s, episode.observed.speed_mps)[step]
        label = (
            f"{episode.episode_id}, t = {frames.time_s[step]:.2f} s: {title}\n"
            f"tracked v = {frames.speed_mps[step]:.1f} m/s, a = {frames.features[step, -1]:+.1f} m/s$^2$ "
            f"(true {episode.observed.speed_mps[step]:.1f}, {true_accel:+.1f})"
        )
        draw_map_panel(axes[row, 0], episode, frames, step, standard, f"Standard grid (ego lidar)\n{label}")
        mesh = draw_map_panel(axes[row, 1], episode, frames, step, posterior, "People as sensors (paper recipe)")
        if calibrated is not None:
            tuned = calibrated.posterior(frames.features[step : step + 1], frames.cell_states[step : step + 1], ism)[0]
            draw_map_panel(axes[row, 2], episode, frames, step, tuned, "People as sensors, calibrated prior")
        draw_map_panel(axes[row, n_cols - 1], episode, frames, step, frames.truth[step].astype(float), "Ground truth")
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
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def _fig4(
    path: Path, examples: dict[str, tuple[Episode, EpisodeFrames, int]], model: PeopleAsSensors, note: str = ""
) -> None:
    fig = fig4_figure(examples, model, note)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig4_figure(examples: dict[str, tuple[Episode, EpisodeFrames, int]], model: PeopleAsSensors, note: str = "") -> Any:
    """Fig. 4 as a matplotlib Figure (the caller saves and closes it)."""
    fig, (ax_grid, ax_bar) = plt.subplots(
        1, 2, figsize=(14, 6.2), gridspec_kw={"width_ratios": [1.1, 1]}, layout="constrained"
    )
    example = examples.get("driver slows down") or next(iter(examples.values()), None)
    table = model.sensor_model_
    assert isinstance(table, EmpiricalCellModel), "Fig. 4 shows the paper's counted k-means model"
    k = table.n_actions_
    centroids = model.encoder_.centroids()
    n_samples = (centroids.shape[1] - 1) // 2
    if example is not None:
        _, frames, step = example
        truth = frames.truth[step]
        static = truth & frames.vehicle_cells[step]
        # 0 free, 1 occupied by a static obstacle (shelter, building), 2 occupied by a pedestrian
        kinds = np.where(static, 1, np.where(truth, 2, 0))
        palette = matplotlib.colors.ListedColormap(["white", "#7f7f7f", "black"])
        ax_grid.imshow(kinds, origin="lower", cmap=palette, vmin=-0.5, vmax=2.5, extent=frames.geometry.extent_m)
        ped = np.argwhere(truth & ~frames.vehicle_cells[step])
        cell = tuple(int(v) for v in (ped[0] if len(ped) else np.argwhere(truth)[0]))
        x, y = frames.geometry.xy_from_ij(np.array(cell))
        res = frames.geometry.resolution_m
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
            f"Ground-truth grid ahead of the observed driver (1 m cells)\nt = {frames.time_s[step]:.2f} s "
            f"of {frames.episode_id}",
            fontsize=12,
        )
        ax_grid.set_xlabel("ahead of the driver's centre, x [m]", fontsize=11)
        ax_grid.set_ylabel("left of the driver, y [m]", fontsize=11)
        ax_grid.tick_params(labelsize=10)
        flat = cell[0] * frames.geometry.shape[1] + cell[1]
        lik = np.exp(table.log_likelihood()[:, flat, :])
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


def _fig6(path: Path, results: list[Any], note: str = "") -> None:
    """psi over normalised time: all methods (left), and the people-as-sensors curves alone (right).

    The standard grid peaks an order of magnitude above the others, so on one linear axis the
    others would lie flat on zero; the right panel has their own scale.
    """
    fig, (ax_all, ax_pas) = plt.subplots(1, 2, figsize=(13, 4.6), layout="constrained")
    for name, (label, colour, style) in METHOD_STYLES.items():
        if name not in results[0].psi:
            continue
        trials = [TrialScores(r.episode_id, r.psi[name], r.tau) for r in results]
        centres, mean, sem = normalised_time_curve(trials)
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
        f"Fig. 6: psi over time, mean ± standard error over {len(results)} test trials" + (f"\n{note}" if note else ""),
        fontsize=12,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def lead_time_curves(trials: list[Any], methods: list[str], warning: dict[str, float]) -> dict[str, Any]:
    """Per method: (false-warning shares, mean leads) over thresholds, sorted, and the point at the
    validation threshold. Thresholds: the breakpoints of the false-warning share (just above each
    maximum score of a trial without a hidden pedestrian) and quantiles of all frame scores."""
    from pasmap.evaluation.driver_evidence import lead_time_curve

    curves = {}
    for method in methods:
        scores = np.concatenate([t.frame_score[method] for t in trials])
        negative_max = np.array([t.frame_score[method].max() for t in trials if not t.has_hidden_pedestrian])
        grid = np.unique(
            np.concatenate(
                [
                    np.quantile(scores, np.linspace(0.0, 1.0, 41)),
                    np.quantile(negative_max, np.linspace(0.0, 1.0, 61)) if negative_max.size else [],
                    np.nextafter(negative_max, np.inf) if negative_max.size <= 200 else [],
                    [warning[method], 1.0 + 1e-9],
                ]
            )
        )
        lead, false = lead_time_curve(trials, method, grid)
        order = np.lexsort((lead, false))
        at, at_false = lead_time_curve(trials, method, [warning[method]])
        curves[method] = (false[order], lead[order], float(at_false[0]), float(at[0]))
    return curves


def write_lead_time_figure(
    path: Path,
    trials: list[Any],
    methods: list[str],
    warning: dict[str, float],
    max_false_share: float = 0.1,
    note: str = "",
) -> None:
    """Mean warning lead time against the share of trials without a hidden pedestrian that warn.

    Small multiples: one panel per method (its curve over thresholds in colour, every other
    method in light grey behind it, so no line hides another), the point at the warning threshold
    fixed before the test trials marked, on a square-root false-warning axis so the operating
    region (at most 0.2) is not squeezed. Test trials.
    """
    fig = lead_time_figure(trials, methods, warning, max_false_share, note)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def lead_time_figure(
    trials: list[Any], methods: list[str], warning: dict[str, float], max_false_share: float = 0.1, note: str = ""
) -> Any:
    """The figure of :func:`write_lead_time_figure` (the caller saves and closes it)."""
    curves = lead_time_curves(trials, methods, warning)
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
    n_negative = sum(not t.has_hidden_pedestrian for t in trials)
    n_eligible = sum(t.t_lidar is not None for t in trials)
    fig.suptitle(
        "Warning lead time vs false warnings, one panel per method (grey: the other methods)\n"
        f"x: share of the {n_negative} test trials without a hidden pedestrian that warn; y: mean lead over the "
        f"{n_eligible} trials whose pedestrian is hidden, then seen by the lidar (0 when no warning before)\n"
        f"dot: warning threshold fixed on out-of-fold training and validation scores (target: at most {max_false_share:g} false, dotted line)"
        + (f"\n{note}" if note else ""),
        fontsize=9,
    )
    return fig
