"""Figures of the DUT study, drawn from the saved results only (:data:`~.figure_data.FIGURE_DATA`).

``dut_crossing.png``: the crossing over the top-view background; ``dut_fig5_examples.png``: Fig. 5
on real drivers. Headless (Agg). The DUT frame has y pointing down the image, so every panel
inverts its y axis to look like the top-view video. ``pasmap plot dut --from DIR`` calls
:func:`redraw`; the run draws through the same function after writing the file.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from pasmap.errors import PasmapError  # noqa: E402
from pasmap.experiments.dut.figure_data import FIGURE_DATA  # noqa: E402

__all__ = ["FIGURES", "redraw"]

#: The figures of the study, in the results folder.
FIGURES = ("dut_crossing.png", "dut_fig5_examples.png")

_PNG: dict[str, Any] = {"dpi": 100, "metadata": {"Software": None}}
_COLUMN_TITLES = ("Standard grid", "People as sensors (paper)", "People as sensors, calibrated", "Ground truth")


def redraw(results_dir: Path, out_dir: Path) -> list[Path]:
    """Draw every DUT figure from ``results_dir`` into ``out_dir``; the paths written.

    Raises
    ------
    PasmapError
        When ``results_dir`` lacks :data:`~pasmap.experiments.dut.figure_data.FIGURE_DATA`.
    """
    source = Path(results_dir) / FIGURE_DATA
    if not source.is_file():
        raise PasmapError(
            f"{source}: not found; it is written by `pasmap reproduce dut --dut DUT.zip --out {results_dir}`"
        )
    with np.load(source, allow_pickle=False) as npz:
        arrays = {name: npz[name] for name in npz.files}
    paths = [Path(out_dir) / name for name in FIGURES]
    _crossing(paths[0], arrays)
    _fig5(paths[1], arrays)
    return paths


def _ragged(arrays: dict[str, NDArray[Any]], prefix: str) -> list[NDArray[np.float64]]:
    xy, lengths = arrays[f"{prefix}_xy"], arrays[f"{prefix}_lengths"]
    return np.split(xy, np.cumsum(lengths)[:-1]) if lengths.size else []


def _background(raw: NDArray[np.uint8]) -> NDArray[np.float64] | None:
    if raw.size == 0:
        return None
    image = plt.imread(io.BytesIO(raw.tobytes()), format="png")
    if image.ndim == 3:  # luminance only: the figure stays small and the overlays stand out
        image = image[..., :3] @ np.array([0.299, 0.587, 0.114])
    return image


def _crossing(path: Path, a: dict[str, NDArray[Any]]) -> None:
    clip = str(a["crossing_clip"])
    image = _background(a["crossing_background_png"])
    fig, ax = plt.subplots(figsize=(8.5, 7.5))
    if image is not None:
        x0, x1, y0, y1 = (float(v) for v in a["crossing_background_extent_m"])
        ax.imshow(image, extent=(x0, x1, y0, y1), cmap="gray", vmin=0, vmax=1, alpha=0.8, zorder=0)
    for k, xy in enumerate(_ragged(a, "crossing_pedestrians")):
        ax.plot(*xy.T, color="white", lw=0.5, alpha=0.5, label=f"pedestrian paths ({clip})" if k == 0 else None)
    points, in_band = a["crossing_points_xy_m"], a["crossing_in_band"]
    ax.scatter(*points[~in_band].T, s=10, color="tab:gray", label="pedestrian crossing (outside band)")  # type: ignore[misc]  # *xy.T: mypy cannot count the unpacked args
    ax.scatter(*points[in_band].T, s=10, color="tab:red", label="pedestrian crossing (in band)")  # type: ignore[misc]  # *xy.T: mypy cannot count the unpacked args
    for k, edge in enumerate(a["crossing_band_edges_m"]):
        ax.plot(
            *edge.T,
            color="gold",
            lw=2 if k != 1 else 1,
            ls="-" if k != 1 else "--",
            label="inferred crossing band" if k == 0 else None,
        )
    for line, labelled in zip(a["crossing_lanes_m"], a["crossing_lane_labelled"], strict=True):
        ax.plot(*line.T, color="tab:cyan", lw=1, ls=":", label="vehicle lanes (5-95%)" if labelled else None)
    colours = plt.get_cmap("tab20")
    drivers = _ragged(a, "crossing_drivers")
    for k, xy in enumerate(drivers):
        ax.plot(*xy.T, color=colours(k % 20), lw=1.6, label="observed drivers, t = 0 to T" if k == 0 else None)
        ax.annotate(
            "", xy=xy[-1], xytext=xy[max(len(xy) - 8, 0)], arrowprops={"arrowstyle": "->", "color": colours(k % 20)}
        )
    for corners in a["crossing_parked_corners_m"]:
        ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor="tab:purple", lw=1.5))
    ax.set_aspect("equal")
    ax.set_xlim(15, 50)
    ax.set_ylim(35, 5)  # y points down the image
    ax.set_xlabel("x [m] (common frame)")
    ax.set_ylabel("y [m] (down the image)")
    ax.legend(loc="lower right", fontsize=7)
    bg = f"background: {clip}" if image is not None else "no background image"
    ax.set_title(
        f"DUT crosswalk: {len(drivers)} observed drivers, {points.shape[0]} pedestrian "
        f"crossings ({bg}; parked cars in purple)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, **{**_PNG, "dpi": 90})  # a photo background: keep the PNG small
    plt.close(fig)


def _panel(ax: Any, a: dict[str, NDArray[Any]], prefix: str, column: int, title: str) -> Any:
    world = a[f"{prefix}_cells_xy_m"]
    ax.set_facecolor("#dde8f0")
    mesh = ax.pcolormesh(
        world[..., 0], world[..., 1], a[f"{prefix}_maps"][column], cmap="Greys", vmin=0, vmax=1, shading="flat"
    )
    for corners, colour, label in (
        (a[f"{prefix}_ego_corners_m"], "tab:orange", "virtual ego"),
        (a[f"{prefix}_observed_corners_m"], "tab:blue", "observed driver"),
    ):
        ax.add_patch(Polygon(corners, closed=True, color=colour, alpha=0.9, label=label))
    pedestrians, vehicles = iter(a[f"{prefix}_pedestrians_xy_m"]), iter(a[f"{prefix}_vehicle_corners_m"])
    for kind in a[f"{prefix}_other_kinds"]:
        if kind == 0:
            ax.add_patch(Circle(next(pedestrians), 0.2, color="tab:red", label="pedestrian"))
        else:
            ax.add_patch(Polygon(next(vehicles), closed=True, color="tab:purple", alpha=0.6, label="other vehicle"))
    ego = a[f"{prefix}_ego_xy_m"]
    ax.set_aspect("equal")
    pad = 2.0
    ax.set_xlim(min(world[..., 0].min(), ego[0]) - pad, max(world[..., 0].max(), ego[0]) + pad)
    ax.set_ylim(max(world[..., 1].max(), ego[1]) + pad, min(world[..., 1].min(), ego[1]) - pad)
    if title:
        ax.set_title(title, fontsize=10)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.tick_params(labelsize=7)
    return mesh


def _fig5(path: Path, a: dict[str, NDArray[Any]]) -> None:
    n_examples = int(a["n_examples"])
    n = max(n_examples, 1)
    fig, axes = plt.subplots(n, 4, figsize=(13, 4.1 * n + 1.0), squeeze=False, layout="constrained")
    mesh = None
    for row in range(n_examples):
        prefix = f"example{row}"
        for col, label in enumerate(_COLUMN_TITLES):
            mesh = _panel(axes[row, col], a, prefix, col, label if row == 0 else "")
        axes[row, 0].set_ylabel(str(a[f"{prefix}_caption"]), fontsize=8)
    if not n_examples:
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
        f"darker = more likely occupied)\n{int(a['n_drivers'])} observed drivers; {str(a['settled_rule'])}",
        fontsize=10,
    )
    fig.savefig(path, **_PNG)
    plt.close(fig)
