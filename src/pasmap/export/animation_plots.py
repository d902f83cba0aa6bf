"""A replay as a short GIF (matplotlib + Pillow), for people without Foxglove.

Two panels, both in world metres on the map's own extent: the ego-only standard grid and the
people-as-sensors map, on one grey scale (darker = more likely occupied, with its colour bar),
with the outlines of the ego, the tracked cars, the true pedestrians and the static obstacles
named in a legend below. The layout is fixed once, so every frame has the same axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pasmap.export.replay_data import Box, ReplayStep

__all__ = ["OUTLINE_STYLES", "OUTSIDE_MAP", "replay_extent_m", "write_replay_gif"]

#: Background where a frame's map does not reach (not "free": white is p = 0).
OUTSIDE_MAP = "#cfe0ee"

#: How each kind of box is outlined: (legend label, colour); the hues of the occupancy figures.
OUTLINE_STYLES: dict[str, tuple[str, str]] = {
    "ego": ("ego car (carries the lidar)", "#E69F00"),
    "vehicle": ("tracked car (a driver the map reads)", "#0072B2"),
    "pedestrian_truth": ("pedestrian (ground truth)", "#E41A1C"),
    "static": ("static obstacle", "#009E73"),
    "stop_point": ("planned stop point (closed loop)", "#CC79A7"),
    "risk_cell": ("risk cell: hidden, p >= tau (closed loop)", "#F0E442"),
}
#: Kinds drawn only in closed-loop replays: in the legend only when some frame has one.
_CLOSED_LOOP_KINDS = ("stop_point", "risk_cell")


def replay_extent_m(steps: Sequence[ReplayStep], pad_m: float = 10.0) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` [m]: the view every frame of the replay shares.

    The region the ego, the tracked cars and the pedestrians move through (all steps), padded by
    ``pad_m`` and clipped to the union of the maps; without such boxes, the union of the maps.
    Static obstacles (buildings along the street) do not widen it.
    """
    if not steps:
        raise ValueError("a replay needs at least one step")
    extents = np.array([s.geometry.extent_m for s in steps])
    maps = (extents[:, 0].min(), extents[:, 1].max(), extents[:, 2].min(), extents[:, 3].max())
    xy = np.array([(b.x_m, b.y_m) for s in steps for b in (s.ego, *s.boxes) if b.kind != "static"])
    if xy.size == 0:
        return tuple(float(v) for v in maps)  # type: ignore[return-value]
    x0, y0 = xy.min(axis=0) - pad_m
    x1, y1 = xy.max(axis=0) + pad_m
    return (float(max(x0, maps[0])), float(min(x1, maps[1])), float(max(y0, maps[2])), float(min(y1, maps[3])))


def _corners(b: Box) -> np.ndarray:
    c, s = np.cos(b.heading_rad), np.sin(b.heading_rad)
    hl, hw = b.length_m / 2, b.width_m / 2
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([b.x_m, b.y_m])


def _outline(b: Box) -> Any:
    from matplotlib.patches import Circle, Polygon

    colour = OUTLINE_STYLES.get(b.kind, OUTLINE_STYLES["static"])[1]
    if b.kind == "risk_cell":
        return Polygon(_corners(b), closed=True, fill=True, facecolor=colour, edgecolor=colour, lw=0.5, alpha=0.5)
    if b.kind == "pedestrian_truth":
        return Circle((b.x_m, b.y_m), max(b.width_m / 2, 0.7), fill=False, edgecolor=colour, lw=1.8)
    return Polygon(_corners(b), closed=True, fill=False, edgecolor=colour, lw=1.5)


def write_replay_gif(
    path: str | Path, steps: Sequence[ReplayStep], max_frames: int = 60, fps: int = 10, title: str = ""
) -> Path:
    """Standard grid and fused map side by side, every n-th step so at most ``max_frames`` frames.

    Parameters
    ----------
    path : str or Path
        Output GIF.
    steps : sequence of ReplayStep
    max_frames : int
    fps : int
        Frames per second of the GIF.
    title : str
        What is replayed (for example the trial id), shown above the panels with the time.

    Returns
    -------
    Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out = Path(path)
    stride = max(1, int(np.ceil(len(steps) / max_frames)))
    chosen = list(steps[::stride])
    x_lo, x_hi, y_lo, y_hi = replay_extent_m(chosen)
    aspect = (y_hi - y_lo) / max(x_hi - x_lo, 1e-9)
    panel_in = 4.2
    fig, axes = plt.subplots(
        1, 2, figsize=(2 * panel_in + 1.2, panel_in * aspect + 1.3), dpi=80, layout="constrained", sharey=True
    )
    images: list[Any] = []
    for ax, name in zip(axes, ("standard grid (ego lidar only)", "people as sensors (fused map)"), strict=True):
        x0, x1, y0, y1 = chosen[0].geometry.extent_m
        images.append(
            ax.imshow(
                chosen[0].standard if not images else chosen[0].fused,
                origin="lower",
                extent=(x0, x1, y0, y1),
                cmap="Greys",
                vmin=0.0,
                vmax=1.0,
                interpolation="nearest",
            )
        )
        ax.set_facecolor(OUTSIDE_MAP)
        ax.set_xlim(x_lo, x_hi)
        ax.set_ylim(y_lo, y_hi)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.tick_params(labelsize=8)
    axes[0].set_ylabel("y [m]")
    fig.colorbar(images[1], ax=list(axes), shrink=0.85, pad=0.02, label="p(occupied)")
    handles: list[Any] = [
        Line2D(
            [],
            [],
            color=colour,
            lw=2,
            marker="o" if kind == "pedestrian_truth" else "s",
            markerfacecolor="none",
            ls="none",
            ms=8,
            label=label,
        )
        for kind, (label, colour) in OUTLINE_STYLES.items()
        if kind not in _CLOSED_LOOP_KINDS or any(b.kind == kind for step in chosen for b in step.boxes)
    ]
    handles.append(Patch(facecolor=OUTSIDE_MAP, edgecolor="0.6", label="outside the map"))
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    heading = fig.suptitle("", fontsize=10)
    fig.canvas.draw()
    fig.set_layout_engine("none")  # the layout of the first frame holds for all: no jumping axes
    drawn: list[Any] = []

    def draw(k: int) -> list[Any]:
        step = chosen[k]
        extent = step.geometry.extent_m
        for image, values in zip(images, (step.standard, step.fused), strict=True):
            image.set_data(values)
            image.set_extent(extent)
        for patch in drawn:
            patch.remove()
        drawn.clear()
        for ax in axes:
            for b in (*step.boxes, step.ego):
                drawn.append(ax.add_patch(_outline(b)))
        if step.texts:
            drawn.append(
                axes[1].text(
                    0.02,
                    0.02,
                    "\n".join(step.texts),
                    transform=axes[1].transAxes,
                    fontsize=7,
                    color="white",
                    va="bottom",
                    bbox={"facecolor": "black", "alpha": 0.5, "pad": 2},
                )
            )
        heading.set_text(f"{title + ':  ' if title else ''}t = {step.time_s:.1f} s   (darker = more likely occupied)")
        return []

    animation = FuncAnimation(fig, draw, frames=len(chosen), blit=False)
    animation.save(str(out), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return out
