"""The DUT interactions mapped and cut to their scored steps and cells, and the crossing band per fold."""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from pasmap.datasets.crosswalk import CrosswalkEstimate
from pasmap.datasets.dut import DutClip, infer_dut_crosswalk
from pasmap.errors import PasmapError
from pasmap.experiments.dut.config import DutExperimentConfig
from pasmap.experiments.engine import run_tasks
from pasmap.geometry import world_from_body_points
from pasmap.pipeline import EpisodeFrames, map_episode
from pasmap.trajectory import Episode

__all__ = ["PreparedInteraction", "crosswalk_per_fold", "prepare", "prepare_placements", "tracked_mask"]


@dataclass(frozen=True)
class PreparedInteraction:
    """One interaction's scored steps, ready for fitting and scoring.

    Attributes
    ----------
    episode : Episode
    frames : EpisodeFrames
    steps : ndarray of shape (n,), int
        The scored (valid) steps: t = 0 .. T.
    features : ndarray of shape (n, n_features)
    truth, cell_states : ndarray of shape (n, rows, cols)
    valid : ndarray of shape (n, rows, cols), bool
        Scored cells: inside the tracked area and not covered by a vehicle.
    """

    episode: Episode
    frames: EpisodeFrames
    steps: NDArray[np.int64]
    features: NDArray[np.float64]
    truth: NDArray[np.bool_]
    cell_states: NDArray[np.int8]
    valid: NDArray[np.bool_]

    def group(self, split: str) -> str:
        """The interaction's clip or session."""
        return self.episode.labels["clip" if split == "clip" else "session"]


def tracked_mask(frames: EpisodeFrames, clip: DutClip, margin_m: float) -> NDArray[np.bool_]:
    """Cells whose centre lies inside the clip's crop shrunk by ``margin_m``, shape (T, rows, cols)."""
    x0, y0, x1, y1 = clip.crop_bounds_m(margin_m)
    centres = frames.geometry.cell_centers_xy_m()
    pose = frames.driver_pose
    world = world_from_body_points(
        centres[None], pose[:, None, None, 0], pose[:, None, None, 1], pose[:, None, None, 2]
    )
    return (world[..., 0] >= x0) & (world[..., 0] <= x1) & (world[..., 1] >= y0) & (world[..., 1] <= y1)


def prepare(
    episodes: Sequence[Episode], clips: dict[str, DutClip], config: DutExperimentConfig, progress: bool, desc: str
) -> list[PreparedInteraction]:
    """Map every episode and cut it to its scored steps and cells (episodes without one are dropped)."""
    prepared = []
    for episode in tqdm(episodes, desc=desc, unit="interaction", disable=not progress, file=sys.stderr):
        frames = map_episode(episode, config.mapping)
        steps = np.flatnonzero(frames.valid_step)
        if steps.size == 0:
            continue
        valid = tracked_mask(frames, clips[episode.labels["clip"]], config.tracked_margin_m) & ~frames.vehicle_cells
        prepared.append(PreparedInteraction(
            episode, frames, steps, frames.features[steps], frames.truth[steps], frames.cell_states[steps],
            valid[steps],
        ))  # fmt: skip
    return prepared


def _prepare_task(
    task: tuple[str, Sequence[Episode]], shared: tuple[dict[str, DutClip], DutExperimentConfig]
) -> list[PreparedInteraction]:
    """Task of the engine: one placement's episodes through :func:`prepare`."""
    clips, config = shared
    return prepare(task[1], clips, config, False, task[0])


def prepare_placements(
    episodes: Mapping[str, Sequence[Episode]],
    clips: dict[str, DutClip],
    config: DutExperimentConfig,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
) -> dict[str, list[PreparedInteraction]]:
    """:func:`prepare` of every placement's episodes (by placement name), one engine task each.

    ``scheduler``, ``workers`` and ``progress`` as :func:`pasmap.experiments.engine.run_tasks`;
    mapping is deterministic, so the interactions do not depend on them.
    """
    tasks = list(episodes.items())
    done = run_tasks(
        _prepare_task,
        tasks,
        (clips, config),
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        desc="mapping",
        unit="placement",
    )
    return {name: prepared for (name, _), prepared in zip(tasks, done, strict=True)}


def crosswalk_per_fold(clips: list[DutClip], estimate: CrosswalkEstimate) -> dict[str, Any]:
    """The crossing band inferred without each clip, against the band from all clips.

    The band is a map prior (where the crosswalk is); inferring it inside each leave-one-clip-out
    fold from the training clips only is the leak-free alternative. This records how far each
    fold's band lies from the one used, so that a reader can see whether it matters.
    """
    rows: dict[str, dict[str, Any]] = {}
    cw = estimate.crosswalk
    for clip in clips:
        rest = [c for c in clips if c.name != clip.name]
        if not rest:
            continue
        try:
            other = infer_dut_crosswalk(rest).crosswalk
        except PasmapError as error:  # too few crossings without this clip
            rows[clip.name] = {"error": str(error)}
            continue
        heading = float(np.degrees(np.angle(np.exp(1j * (other.line_heading_rad - cw.line_heading_rad)))))
        rows[clip.name] = {
            "center_shift_m": float(np.hypot(*(np.asarray(other.center_xy_m) - np.asarray(cw.center_xy_m)))),
            "line_heading_change_deg": heading,
            "width_change_m": float(other.width_m - cw.width_m),
        }
    ok = [r for r in rows.values() if "error" not in r]
    return {
        "folds": rows,
        "max_center_shift_m": max((r["center_shift_m"] for r in ok), default=float("nan")),
        "max_abs_heading_change_deg": max((abs(r["line_heading_change_deg"]) for r in ok), default=float("nan")),
        "max_abs_width_change_m": max((abs(r["width_change_m"]) for r in ok), default=float("nan")),
    }
