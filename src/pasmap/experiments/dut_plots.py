"""Figures of the DUT study: the crossing over the top-view background, and Fig. 5 on real drivers.

Headless (Agg). The DUT frame has y pointing down the image, so every panel inverts its y axis
to look like the top-view video.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from pasmap.actionlets import acceleration_mps2  # noqa: E402
from pasmap.datasets.crosswalk import CrosswalkEstimate  # noqa: E402
from pasmap.datasets.dut import DutClip, DutSource  # noqa: E402
from pasmap.errors import DataFormatError  # noqa: E402
from pasmap.experiments.settled_steps import SettledRule, settled_steps  # noqa: E402
from pasmap.geometry import world_from_body_points  # noqa: E402
from pasmap.lidar import CellState  # noqa: E402

__all__ = ["pick_examples", "write_figures"]

_PNG: dict[str, Any] = {"dpi": 100, "metadata": {"Software": None}}


def write_figures(
    out: Path,
    dut_path: Path,
    clips: Sequence[DutClip],
    estimate: CrosswalkEstimate,
    data: Sequence[Any],
    posteriors: dict[str, list[np.ndarray]],
    config: Any,
) -> None:
    """Write ``dut_crossing.png`` and ``dut_fig5_examples.png`` into ``out``."""
    _crossing(out / "dut_crossing.png", dut_path, clips, estimate, data)
    _fig5(out / "dut_fig5_examples.png", data, posteriors, config)


def _background(dut_path: Path, clip: DutClip) -> np.ndarray | None:
    try:
        with DutSource(dut_path) as source:
            member = source.background_member(clip.name)
            if not source.exists(member):
                return None
            image = plt.imread(io.BytesIO(source.read_bytes(member)), format="png")
    except (DataFormatError, OSError, ValueError, SyntaxError):
        return None
    if image.ndim == 3:  # luminance only: the figure stays small and the overlays stand out
        image = image[..., :3] @ np.array([0.299, 0.587, 0.114])
    return image


def _band_edges(estimate: CrosswalkEstimate, half_length_m: float = 9.0) -> list[np.ndarray]:
    cw = estimate.crosswalk
    along = np.array([np.cos(cw.line_heading_rad), np.sin(cw.line_heading_rad)])
    normal = np.array([-along[1], along[0]])
    centre = np.asarray(cw.center_xy_m)
    return [
        np.stack([centre + o * normal - half_length_m * along, centre + o * normal + half_length_m * along])
        for o in (-cw.width_m / 2, 0.0, cw.width_m / 2)
    ]


def _crossing(
    path: Path, dut_path: Path, clips: Sequence[DutClip], estimate: CrosswalkEstimate, data: Sequence[Any]
) -> None:
    clip = max(clips, key=lambda c: (len(c.pedestrians), c.name))
    image = _background(dut_path, clip)
    fig, ax = plt.subplots(figsize=(8.5, 7.5))
    if image is not None:
        x0, y0 = clip.offset_m
        w, h = clip.crop_size_px[0] / clip.pixels_per_m, clip.crop_size_px[1] / clip.pixels_per_m
        ax.imshow(image, extent=(x0, x0 + w, y0 + h, y0), cmap="gray", vmin=0, vmax=1, alpha=0.8, zorder=0)
    for k, ped in enumerate(clip.pedestrians):
        ax.plot(
            *ped.xy_m.T, color="white", lw=0.5, alpha=0.5, label=f"pedestrian paths ({clip.name})" if k == 0 else None
        )
    axis = np.array([np.cos(estimate.road_heading_rad), np.sin(estimate.road_heading_rad)])
    normal = np.array([-axis[1], axis[0]])
    crossing_xy = estimate.crossing_along_m[:, None] * axis + np.mean(estimate.road_extent_m) * normal
    ax.scatter(*crossing_xy[~estimate.in_band].T, s=10, color="tab:gray", label="pedestrian crossing (outside band)")  # type: ignore[misc]  # *xy.T: mypy cannot count the unpacked args
    ax.scatter(*crossing_xy[estimate.in_band].T, s=10, color="tab:red", label="pedestrian crossing (in band)")  # type: ignore[misc]  # *xy.T: mypy cannot count the unpacked args
    for k, edge in enumerate(_band_edges(estimate)):
        ax.plot(
            *edge.T,
            color="gold",
            lw=2 if k != 1 else 1,
            ls="-" if k != 1 else "--",
            label="inferred crossing band" if k == 0 else None,
        )
    for lateral in estimate.road_extent_m:
        line = np.stack(
            [
                lateral * normal + a * axis
                for a in (estimate.crossing_along_m.min() - 8, estimate.crossing_along_m.max() + 4)
            ]
        )
        ax.plot(
            *line.T,
            color="tab:cyan",
            lw=1,
            ls=":",
            label="vehicle lanes (5-95%)" if lateral == estimate.road_extent_m[0] else None,
        )
    colours = plt.get_cmap("tab20")
    for k, d in enumerate(data):
        xy = d.episode.observed.xy_m[d.steps]
        ax.plot(*xy.T, color=colours(k % 20), lw=1.6, label="observed drivers, t = 0 to T" if k == 0 else None)
        ax.annotate(
            "", xy=xy[-1], xytext=xy[max(len(xy) - 8, 0)], arrowprops={"arrowstyle": "->", "color": colours(k % 20)}
        )
    for vehicle in clip.vehicles:
        if vehicle.is_parked:
            c, s = np.cos(vehicle.heading_rad[0]), np.sin(vehicle.heading_rad[0])
            body = np.array([[2.25, 0.9], [-2.25, 0.9], [-2.25, -0.9], [2.25, -0.9]])
            corners = body @ np.array([[c, s], [-s, c]]) + vehicle.xy_m[0]
            ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor="tab:purple", lw=1.5))
    ax.set_aspect("equal")
    ax.set_xlim(15, 50)
    ax.set_ylim(35, 5)  # y points down the image
    ax.set_xlabel("x [m] (common frame)")
    ax.set_ylabel("y [m] (down the image)")
    ax.legend(loc="lower right", fontsize=7)
    bg = f"background: {clip.name}" if image is not None else "no background image"
    ax.set_title(
        f"DUT crosswalk: {len(data)} observed drivers, {estimate.crossing_along_m.size} pedestrian "
        f"crossings ({bg}; parked cars in purple)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, **{**_PNG, "dpi": 90})  # a photo background: keep the PNG small
    plt.close(fig)


def pick_examples(
    data: Sequence[Any], n: int = 2, window_s: float = 0.5, rule: SettledRule | None = None
) -> list[tuple[int, int]]:
    """``(interaction, scored step)`` pairs with the most hidden pedestrian cells, from distinct clips.

    Only settled steps qualify (:func:`pasmap.experiments.settled_steps.settled_steps`: the tracked
    window of ``window_s`` agrees with the annotated track), so no example shows the tracker's
    warm-up; interactions without such a step with a hidden pedestrian cell give none.
    Deterministic: ties go to the earlier interaction and step.
    """
    candidates = []
    for k, d in enumerate(data):
        frames, episode = d.frames, d.episode
        settled = settled_steps(
            frames.time_s, frames.speed_mps, frames.accel_mps2, episode.observed.speed_mps, window_s, rule
        )[d.steps]
        hidden = np.where(settled, (d.truth & d.valid & (d.cell_states == CellState.UNKNOWN)).sum(axis=(1, 2)), 0)
        step = int(np.argmax(hidden))
        if hidden[step] > 0:
            candidates.append((-int(hidden[step]), k, step, episode.labels["clip"]))
    picked, clips = [], set()
    for _, k, step, clip in sorted(candidates):
        if clip not in clips:
            picked.append((k, step))
            clips.add(clip)
        if len(picked) == n:
            break
    return picked


def _panel(ax: Any, d: Any, step: int, probability: np.ndarray, title: str) -> Any:
    frames, t = d.frames, int(d.steps[step])
    x0, x1, y0, y1 = frames.geometry.extent_m
    rows, cols = frames.geometry.shape
    xs, ys = np.meshgrid(np.linspace(x0, x1, cols + 1), np.linspace(y0, y1, rows + 1))
    world = world_from_body_points(np.stack([xs, ys], -1), *frames.driver_pose[t])
    shown = np.where(d.valid[step], probability, np.nan)
    ax.set_facecolor("#dde8f0")
    mesh = ax.pcolormesh(world[..., 0], world[..., 1], shown, cmap="Greys", vmin=0, vmax=1, shading="flat")
    episode = d.episode
    for track, colour, label in (
        (episode.ego, "tab:orange", "virtual ego"),
        (episode.observed, "tab:blue", "observed driver"),
    ):
        ax.add_patch(Polygon(track.footprint(t).corners_xy_m(), closed=True, color=colour, alpha=0.9, label=label))
    for other in episode.others:
        if not other.present[t]:
            continue
        if other.width_m < 1.0:
            ax.add_patch(Circle(other.xy_m[t], 0.2, color="tab:red", label="pedestrian"))
        else:
            ax.add_patch(
                Polygon(
                    other.footprint(t).corners_xy_m(), closed=True, color="tab:purple", alpha=0.6, label="other vehicle"
                )
            )
    ax.set_aspect("equal")
    pad = 2.0
    ax.set_xlim(
        min(world[..., 0].min(), episode.ego.xy_m[t, 0]) - pad, max(world[..., 0].max(), episode.ego.xy_m[t, 0]) + pad
    )
    ax.set_ylim(
        max(world[..., 1].max(), episode.ego.xy_m[t, 1]) + pad, min(world[..., 1].min(), episode.ego.xy_m[t, 1]) - pad
    )
    if title:
        ax.set_title(title, fontsize=10)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.tick_params(labelsize=7)
    return mesh


def _fig5(path: Path, data: Sequence[Any], posteriors: dict[str, list[np.ndarray]], config: Any) -> None:
    examples = pick_examples(data, window_s=config.mapping.window.window_s) if data and posteriors else []
    n = max(len(examples), 1)
    columns = (
        ("standard_grid", "Standard grid"),
        ("people_as_sensors", "People as sensors (paper)"),
        ("people_as_sensors_calibrated", "People as sensors, calibrated"),
        (None, "Ground truth"),
    )
    fig, axes = plt.subplots(n, 4, figsize=(13, 4.1 * n + 1.0), squeeze=False, layout="constrained")
    mesh = None
    for row, (k, step) in enumerate(examples):
        d = data[k]
        t = int(d.steps[step])
        true_accel = acceleration_mps2(d.frames.time_s, d.episode.observed.speed_mps)[t]
        hidden = int((d.truth[step] & d.valid[step] & (d.cell_states[step] == CellState.UNKNOWN)).sum())
        head = f"{d.episode.episode_id}, {d.frames.time_s[t] - d.frames.time_s[d.steps[0]]:.1f} s after t = 0\n"
        head += (
            f"tracked v = {d.frames.speed_mps[t]:.1f} m/s, a = {d.features[step, -1]:+.1f} m/s$^2$ "
            f"(annotated {d.episode.observed.speed_mps[t]:.1f}, {true_accel:+.1f})\n"
            f"{hidden} hidden pedestrian cells; y [m]"
        )
        for col, (name, label) in enumerate(columns):
            prob = d.truth[step].astype(float) if name is None else posteriors[name][k][step]
            mesh = _panel(axes[row, col], d, step, prob, label if row == 0 else "")
        axes[row, 0].set_ylabel(head, fontsize=8)
    if not examples:
        axes[0, 0].text(
            0.5, 0.5, "no settled step with a hidden pedestrian", ha="center", transform=axes[0, 0].transAxes
        )
    handles, labels = axes[0, 0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    fig.legend(unique.values(), unique.keys(), loc="outside lower center", ncol=5, fontsize=8)
    if mesh is not None:
        fig.colorbar(mesh, ax=axes, shrink=0.6, label="p(occupied); blue = not scored (untracked or a vehicle)")
    fig.suptitle(
        "DUT, real drivers: standard grid vs people as sensors (models from folds that hold the clip out; "
        f"darker = more likely occupied)\n{len(data)} observed drivers; {SettledRule().describe()}",
        fontsize=10,
    )
    fig.savefig(path, **_PNG)
    plt.close(fig)
