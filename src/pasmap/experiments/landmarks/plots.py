"""Figures of Case 2 (paper Fig. 8): posteriors over the occluded cells, headless (Agg).

Bird's-eye view in the camera car's frame: X lateral [m] to the right, Z forward [m]. The camera car
(the observed driver, blue) stands at the grid's near edge with the ego car (orange) behind it; the
15 cells ahead of the camera car are the region the ego car cannot see; everything else is white.
The functions take plain arrays (:class:`~pasmap.experiments.landmarks.results.FigureData`);
:func:`redraw` reads them from a results folder (what ``pasmap plot landmarks`` and the run both call).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.collections import QuadMesh  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Patch, Rectangle  # noqa: E402
from numpy.typing import ArrayLike  # noqa: E402

from pasmap.experiments.landmarks.results import FigureData, read_figure_data  # noqa: E402

__all__ = ["draw_all", "draw_posterior", "redraw"]

_EGO = "#f28e2b"
_OCCLUDER = "#4e79a7"
_PEDESTRIAN = "#e15759"
_PNG = {"Software": None}  # no version string: identical files for identical inputs


def draw_posterior(
    ax: Axes,
    posterior: ArrayLike,
    x_edges_m: Sequence[float],
    z_edges_m: Sequence[float],
    *,
    pedestrian_xz: ArrayLike | None = None,
    vmax: float | None = None,
    title: str = "",
) -> QuadMesh:
    """Draw one posterior over the grid with the two cars and (optionally) the pedestrian.

    Parameters
    ----------
    ax : matplotlib Axes
    posterior : array of shape (n_z * n_x,)
        Cell probabilities, row-major with Z rows (the grid's cell order).
    x_edges_m, z_edges_m : sequence of float
        Grid edges [m].
    pedestrian_xz : array of shape (2,), optional
        A pedestrian's position estimate [m], drawn as a red disc.
    vmax : float, optional
        Top of the colour scale (default: the largest cell value).
    title : str

    Returns
    -------
    QuadMesh
        The mesh (for a colour bar).
    """
    x_edges, z_edges = np.asarray(x_edges_m, float), np.asarray(z_edges_m, float)
    values = np.asarray(posterior, float).reshape(z_edges.size - 1, x_edges.size - 1)
    top = vmax if vmax is not None else max(float(values.max()), 1e-9)
    mesh = ax.pcolormesh(x_edges, z_edges, values, cmap="Greys", vmin=0.0, vmax=top, edgecolors="0.7", linewidth=0.5)
    xc = 0.5 * (x_edges[:-1] + x_edges[1:])
    zc = 0.5 * (z_edges[:-1] + z_edges[1:])
    for iz, z in enumerate(zc):
        for ix, x in enumerate(xc):
            dark = values[iz, ix] > 0.55 * top
            ax.text(
                x,
                z,
                f"{values[iz, ix]:.3f}",
                ha="center",
                va="center",
                fontsize=6,
                color="white" if dark else "black",
            )
    ax.add_patch(Rectangle((-0.9, -5.0), 1.8, 4.5, color=_OCCLUDER, zorder=3))
    ax.add_patch(Rectangle((-0.9, -12.0), 1.8, 4.5, color=_EGO, zorder=3))
    if pedestrian_xz is not None:
        ax.add_patch(Circle(tuple(np.asarray(pedestrian_xz, float)), 0.6, color=_PEDESTRIAN, zorder=4))
    ax.set_xlim(x_edges[0] - 1, x_edges[-1] + 1)
    ax.set_ylim(-13, z_edges[-1] + 1)
    ax.set_aspect("equal")
    ax.set_xlabel("X, lateral [m]")
    ax.set_ylabel("Z, ahead of the camera car [m]")
    ax.set_title(title, fontsize=9)
    return mesh


def _legend(fig: Figure, *, pedestrian: bool) -> None:
    handles = [
        Patch(color=_OCCLUDER, label="camera car (observed driver; occludes the cells)"),
        Patch(color=_EGO, label="ego car (cannot see the cells)"),
    ]
    if pedestrian:
        handles.append(Patch(color=_PEDESTRIAN, label="a typical stopped sample's pedestrian"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)


def draw_all(data: FigureData, out_dir: Path) -> list[Path]:
    """Write ``fig8_landmark_posterior.png`` and ``landmark_posteriors_by_action.png``.

    ``data.note`` (which data and split the models come from) is added under each title.

    Returns
    -------
    list of Path
        The two files.
    """
    edges = (data.x_edges_m, data.z_edges_m)
    note = data.note
    panels = list(data.stopped.items())
    vmax = max(float(p.max()) for _, p in panels)
    fig, axes = plt.subplots(1, len(panels), figsize=(11, 5.0), layout="constrained")
    meshes = [
        draw_posterior(ax, posterior, *edges, pedestrian_xz=data.example_xz_m, vmax=vmax, title=title)
        for ax, (title, posterior) in zip(np.atleast_1d(axes), panels, strict=True)
    ]
    for ax in list(np.atleast_1d(axes))[1:]:
        ax.set_ylabel("")  # one Z label per row
    fig.colorbar(meshes[0], ax=list(np.atleast_1d(axes)), shrink=0.8, label="p(cell | stopped)")
    _legend(fig, pedestrian=data.example_xz_m is not None)
    fig.suptitle(
        f"Posterior over the occluded cells, camera car stopped (Fig. 8; samples: {data.samples}; "
        "number in a cell: its probability)" + (f"\n{note}" if note else ""),
        fontsize=10,
    )
    first = out_dir / "fig8_landmark_posterior.png"
    fig.savefig(first, dpi=120, metadata=_PNG)
    plt.close(fig)

    n = len(data.by_action)
    fig, axes = plt.subplots(2, n, figsize=(3.0 * n + 1.0, 8.2), layout="constrained", squeeze=False)
    vmax = max(max(float(a.max()), float(b.max())) for _, a, b in data.by_action)
    meshes = []
    for col, (name, linear, extended) in enumerate(data.by_action):
        label = name.replace("_", " ")
        meshes.append(draw_posterior(axes[0, col], linear, *edges, vmax=vmax, title=f"{label}: linear"))
        draw_posterior(axes[1, col], extended, *edges, vmax=vmax, title=f"{label}: extended")
    for ax in axes[:, 1:].ravel():
        ax.set_ylabel("")  # one Z label per row
    fig.colorbar(meshes[0], ax=axes.ravel().tolist(), shrink=0.6, label="p(cell | action)")
    _legend(fig, pedestrian=False)
    fig.suptitle(
        "p(cell | action) with a uniform prior (extended model: no traffic context in view; "
        f"samples: {data.samples})" + (f"\n{note}" if note else ""),
        fontsize=10,
    )
    second = out_dir / "landmark_posteriors_by_action.png"
    fig.savefig(second, dpi=100, metadata=_PNG)
    plt.close(fig)
    return [first, second]


def redraw(results_dir: Path, out_dir: Path) -> list[Path]:
    """Draw both figures of ``pasmap reproduce landmarks`` from the figure data saved in ``results_dir``.

    Parameters
    ----------
    results_dir : Path
        The folder a ``pasmap reproduce landmarks`` run wrote (``figure_data.json``, ``figure_data.npz``).
    out_dir : Path
        An existing folder the PNGs are written to (may be ``results_dir``).

    Returns
    -------
    list of Path
        The two figures.

    Raises
    ------
    PasmapError
        When a figure-data file is missing or damaged.
    """
    return draw_all(read_figure_data(Path(results_dir)), Path(out_dir))
