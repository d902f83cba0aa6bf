"""A replay as a short GIF (matplotlib + Pillow), for people without Foxglove."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pasmap.export.replay_data import ReplayStep

__all__ = ["write_replay_gif"]


def write_replay_gif(path: str | Path, steps: Sequence[ReplayStep], max_frames: int = 60, fps: int = 10) -> Path:
    """Standard grid and fused map side by side, every n-th step so at most ``max_frames`` frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle, Polygon

    out = Path(path)
    stride = max(1, int(np.ceil(len(steps) / max_frames)))
    chosen = list(steps[::stride])
    fig, axes = plt.subplots(1, 2, figsize=(8, 4), dpi=60)

    def corners(b):  # type: ignore[no-untyped-def]
        c, s = np.cos(b.heading_rad), np.sin(b.heading_rad)
        hl, hw = b.length_m / 2, b.width_m / 2
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        return local @ np.array([[c, s], [-s, c]]) + np.array([b.x_m, b.y_m])

    def draw(k: int) -> list:  # type: ignore[type-arg]
        step = chosen[k]
        x0, x1, y0, y1 = step.geometry.extent_m
        for ax, values, title in ((axes[0], step.standard, "standard grid"), (axes[1], step.fused, "people as sensors")):
            ax.clear()
            ax.imshow(values, origin="lower", extent=(x0, x1, y0, y1), cmap="viridis", vmin=0, vmax=1)
            for b in (step.ego, *step.boxes):
                if b.kind == "pedestrian_truth":
                    ax.add_patch(Circle((b.x_m, b.y_m), b.width_m / 2, fill=False, color="red", lw=1.5))
                else:
                    colour = {"ego": "deepskyblue", "vehicle": "orange", "static": "white", "stop_point": "magenta",
                              "risk_cell": "gold"}.get(b.kind, "white")
                    ax.add_patch(Polygon(corners(b), closed=True, fill=b.kind == "risk_cell", color=colour,
                                         lw=1.2, alpha=0.5 if b.kind == "risk_cell" else 1.0))
            ax.set_title(f"{title}  t = {step.time_s:.1f} s", fontsize=9)
            if step.texts:
                ax.text(0.02, 0.02, "\n".join(step.texts), transform=ax.transAxes, fontsize=7, color="white",
                        va="bottom", bbox={"facecolor": "black", "alpha": 0.5, "pad": 2})
            ax.set_xticks([])
            ax.set_yticks([])
        return []

    animation = FuncAnimation(fig, draw, frames=len(chosen), blit=False)
    animation.save(str(out), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return out
