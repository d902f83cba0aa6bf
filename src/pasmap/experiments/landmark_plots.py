"""Figures of Case 2 (paper Fig. 8): posteriors over the occluded cells, headless (Agg).

Bird's-eye view in the camera car's frame: X lateral [m] to the right, Z forward [m]. The camera car
(the observed driver, blue) stands at the grid's near edge with the ego car (orange) behind it; the
15 cells ahead of the camera car are the region the ego car cannot see; everything else is white.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from pasmap.landmarks import cell_likelihoods, posterior_over_cells  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from pasmap.experiments.landmarks import LandmarkConfig, _SplitResult

__all__ = ["draw_all", "draw_posterior"]

_EGO = "#f28e2b"
_OCCLUDER = "#4e79a7"
_PNG = {"Software": None}  # no version string: identical files for identical inputs


def _posterior(model, context_row: np.ndarray | None, action: int, config: LandmarkConfig):  # noqa: ANN001
    grid = config.grid()

    def proba(points: np.ndarray) -> np.ndarray:
        if context_row is None:
            return model.predict_proba(points)
        return model.predict_proba(
            np.hstack([points, np.repeat(context_row[None], len(points), 0)])
        )

    lik = cell_likelihoods(proba, grid, config.subcell_per_axis)
    return posterior_over_cells(lik[:, action])


def draw_posterior(
    ax, posterior: np.ndarray, config: LandmarkConfig, *, pedestrian_xz=None, vmax=None, title=""
):  # noqa: ANN001
    """Draw one posterior over the grid with the two cars and (optionally) the pedestrian."""
    grid = config.grid()
    values = np.asarray(posterior).reshape(grid.n_z, grid.n_x)
    top = vmax if vmax is not None else max(values.max(), 1e-9)
    mesh = ax.pcolormesh(
        grid.x_edges_m,
        grid.z_edges_m,
        values,
        cmap="Greys",
        vmin=0.0,
        vmax=top,
        edgecolors="0.7",
        linewidth=0.5,
    )
    xc = 0.5 * (np.asarray(grid.x_edges_m[:-1]) + np.asarray(grid.x_edges_m[1:]))
    zc = 0.5 * (np.asarray(grid.z_edges_m[:-1]) + np.asarray(grid.z_edges_m[1:]))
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
        ax.add_patch(Circle(tuple(pedestrian_xz), 0.6, color="#e15759", zorder=4))
    x0, x1 = grid.x_edges_m[0], grid.x_edges_m[-1]
    ax.set_xlim(x0 - 1, x1 + 1)
    ax.set_ylim(-13, grid.z_edges_m[-1] + 1)
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Z [m]")
    ax.set_title(title, fontsize=9)
    return mesh


def draw_all(result: _SplitResult, config: LandmarkConfig, out_dir: Path) -> list[Path]:
    """Write ``fig8_landmark_posterior.png`` and ``landmark_posteriors_by_action.png``."""
    from pasmap.experiments.landmarks import ACTIONS

    grid = config.grid()
    test = result.test
    stopped = ACTIONS.index("stopped")
    uniform = np.full(grid.n_cells, 1.0 / grid.n_cells)
    # Example: the stopped test sample whose linear-model score is the median (a typical case).
    rows = np.flatnonzero(test.action == stopped)
    example_xz, example_ctx = None, None
    if rows.size:
        scores = result.scores["paper_linear"].soft[rows]
        pick = rows[np.argsort(scores, kind="stable")[rows.size // 2]]
        example_xz, example_ctx = test.xz_m[pick], test.context[pick]
    ext_ctx = (
        None
        if result.extended_spec.context == "none"
        else (example_ctx if example_ctx is not None else np.zeros(test.context.shape[1]))
    )
    linear = _posterior(result.baseline, None, stopped, config)
    extended = _posterior(result.extended, ext_ctx, stopped, config)
    vmax = max(linear.max(), extended.max(), uniform.max())
    fig, axes = plt.subplots(1, 3, figsize=(11, 4.6), constrained_layout=True)
    draw_posterior(
        axes[0], uniform, config, pedestrian_xz=example_xz, vmax=vmax, title="uniform prior"
    )
    draw_posterior(
        axes[1],
        linear,
        config,
        pedestrian_xz=example_xz,
        vmax=vmax,
        title="people as sensors: linear logit (paper)",
    )
    mesh = draw_posterior(
        axes[2],
        extended,
        config,
        pedestrian_xz=example_xz,
        vmax=vmax,
        title="extended logit (CV-selected)",
    )
    fig.colorbar(mesh, ax=list(axes), shrink=0.8, label="p(cell | stopped)")
    fig.suptitle(
        "Posterior over the occluded cells, camera car stopped (Fig. 8); red: a typical pedestrian"
    )
    first = out_dir / "fig8_landmark_posterior.png"
    fig.savefig(first, dpi=120, metadata=_PNG)
    plt.close(fig)

    fig, axes = plt.subplots(
        2, len(ACTIONS), figsize=(3.0 * len(ACTIONS), 7.6), constrained_layout=True
    )
    panels = []
    for code in range(len(ACTIONS)):
        panels.append(
            (
                _posterior(result.baseline, None, code, config),
                _posterior(
                    result.extended,
                    None if ext_ctx is None else np.zeros_like(ext_ctx),
                    code,
                    config,
                ),
            )
        )
    vmax = max(max(a.max(), b.max()) for a, b in panels)
    for code, (lin, ext) in enumerate(panels):
        name = ACTIONS[code].replace("_", " ")
        draw_posterior(axes[0, code], lin, config, vmax=vmax, title=f"{name}: linear")
        draw_posterior(axes[1, code], ext, config, vmax=vmax, title=f"{name}: extended")
    fig.suptitle(
        "p(cell | action) with a uniform prior (extended model: no traffic context in view)"
    )
    second = out_dir / "landmark_posteriors_by_action.png"
    fig.savefig(second, dpi=100, metadata=_PNG)
    plt.close(fig)
    return [first, second]
