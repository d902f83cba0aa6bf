"""What the DUT figures draw, taken from the run and saved beside the tables (``dut_figure_data.npz``).

:mod:`pasmap.experiments.dut.plots` draws both figures from this file alone, so that
``pasmap plot dut --from DIR`` redraws them without the dataset and without fitting: the top-view
background of the clip shown (its PNG bytes, as in the dataset), the pedestrian paths, the
inferred crossing band and lanes, the observed drivers' paths and the parked cars of
``dut_crossing.png``; and, for each example of ``dut_fig5_examples.png`` (:func:`pick_examples`),
the cell outlines in the world, the maps of every column, the vehicles, pedestrians and the row's
caption.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pasmap.actionlets import acceleration_mps2
from pasmap.datasets.crosswalk import CrosswalkEstimate
from pasmap.datasets.dut import DutClip, DutSource
from pasmap.errors import DataFormatError
from pasmap.experiments.dut.prepare import PreparedInteraction
from pasmap.experiments.settled_steps import SettledRule, settled_steps
from pasmap.geometry import world_from_body_points
from pasmap.lidar import CellState

__all__ = ["FIGURE_DATA", "FIG5_METHODS", "pick_examples", "write_figure_data"]

#: The file, in the results folder.
FIGURE_DATA = "dut_figure_data.npz"
#: The map columns of Fig. 5 (a last column shows the ground truth).
FIG5_METHODS = ("standard_grid", "people_as_sensors", "people_as_sensors_calibrated")

Arrays = dict[str, NDArray[np.generic]]


def pick_examples(
    data: Sequence[PreparedInteraction], n: int = 2, window_s: float = 0.5, rule: SettledRule | None = None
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


def _background_png(dut_path: Path, clip: DutClip) -> bytes:
    """The clip's top-view background as stored in the dataset (empty when it has none or it is unreadable)."""
    from PIL import Image  # matplotlib's own PNG reader; the figure decodes the same bytes

    try:
        with DutSource(dut_path) as source:
            member = source.background_member(clip.name)
            if not source.exists(member):
                return b""
            raw = source.read_bytes(member)
        with Image.open(io.BytesIO(raw)) as image:
            image.load()
    except (DataFormatError, OSError, ValueError, SyntaxError):
        return b""
    return raw


def _ragged(paths: Sequence[NDArray[np.float64]], prefix: str) -> Arrays:
    """Paths of different lengths as one (n, 2) array and their lengths."""
    return {
        f"{prefix}_xy": np.concatenate([p for p in paths]) if paths else np.zeros((0, 2)),
        f"{prefix}_lengths": np.array([len(p) for p in paths], dtype=np.int64),
    }


def _crossing_data(
    dut_path: Path, clips: Sequence[DutClip], estimate: CrosswalkEstimate, data: Sequence[PreparedInteraction]
) -> Arrays:
    clip = max(clips, key=lambda c: (len(c.pedestrians), c.name))
    x0, y0 = clip.offset_m
    w, h = clip.crop_size_px[0] / clip.pixels_per_m, clip.crop_size_px[1] / clip.pixels_per_m
    axis = np.array([np.cos(estimate.road_heading_rad), np.sin(estimate.road_heading_rad)])
    normal = np.array([-axis[1], axis[0]])
    cw = estimate.crosswalk
    along = np.array([np.cos(cw.line_heading_rad), np.sin(cw.line_heading_rad)])
    across = np.array([-along[1], along[0]])
    centre = np.asarray(cw.center_xy_m)
    half_length_m = 9.0
    ends = (estimate.crossing_along_m.min() - 8, estimate.crossing_along_m.max() + 4)
    parked = []
    for vehicle in clip.vehicles:
        if vehicle.is_parked:
            c, s = np.cos(vehicle.heading_rad[0]), np.sin(vehicle.heading_rad[0])
            body = np.array([[2.25, 0.9], [-2.25, 0.9], [-2.25, -0.9], [2.25, -0.9]])
            parked.append(body @ np.array([[c, s], [-s, c]]) + vehicle.xy_m[0])
    return {
        "crossing_clip": np.array(clip.name),
        "crossing_background_png": np.frombuffer(_background_png(dut_path, clip), dtype=np.uint8),
        "crossing_background_extent_m": np.array([x0, x0 + w, y0 + h, y0]),
        **_ragged([ped.xy_m for ped in clip.pedestrians], "crossing_pedestrians"),
        "crossing_points_xy_m": estimate.crossing_along_m[:, None] * axis + np.mean(estimate.road_extent_m) * normal,
        "crossing_in_band": np.asarray(estimate.in_band, dtype=bool),
        "crossing_band_edges_m": np.stack(
            [
                np.stack([centre + o * across - half_length_m * along, centre + o * across + half_length_m * along])
                for o in (-cw.width_m / 2, 0.0, cw.width_m / 2)
            ]
        ),  # fmt: skip
        "crossing_lanes_m": np.stack(
            [np.stack([lateral * normal + a * axis for a in ends]) for lateral in estimate.road_extent_m]
        ),  # fmt: skip
        "crossing_lane_labelled": np.array(
            [lateral == estimate.road_extent_m[0] for lateral in estimate.road_extent_m]
        ),
        **_ragged([d.episode.observed.xy_m[d.steps] for d in data], "crossing_drivers"),
        "crossing_parked_corners_m": np.array(parked).reshape(-1, 4, 2),
    }


def _example_data(d: PreparedInteraction, step: int, maps: dict[str, NDArray[np.float64]], prefix: str) -> Arrays:
    frames, episode, t = d.frames, d.episode, int(d.steps[step])
    ego = episode.ego
    assert ego is not None  # every DUT interaction has its virtual ego
    true_accel = acceleration_mps2(frames.time_s, episode.observed.speed_mps)[t]
    hidden = int((d.truth[step] & d.valid[step] & (d.cell_states[step] == CellState.UNKNOWN)).sum())
    head = f"{episode.episode_id}, {frames.time_s[t] - frames.time_s[d.steps[0]]:.1f} s after t = 0\n"
    head += (
        f"tracked v = {frames.speed_mps[t]:.1f} m/s, a = {d.features[step, -1]:+.1f} m/s$^2$ "
        f"(annotated {episode.observed.speed_mps[t]:.1f}, {true_accel:+.1f})\n"
        f"{hidden} hidden pedestrian cells; y [m]"
    )
    x0, x1, y0, y1 = frames.geometry.extent_m
    rows, cols = frames.geometry.shape
    xs, ys = np.meshgrid(np.linspace(x0, x1, cols + 1), np.linspace(y0, y1, rows + 1))
    columns = [maps[name] for name in FIG5_METHODS] + [d.truth[step].astype(float)]
    kinds, pedestrians, vehicles = [], [], []
    for other in episode.others:
        if not other.present[t]:
            continue
        if other.width_m < 1.0:
            kinds.append(0)
            pedestrians.append(other.xy_m[t])
        else:
            kinds.append(1)
            vehicles.append(other.footprint(t).corners_xy_m())
    return {
        f"{prefix}_caption": np.array(head),
        f"{prefix}_cells_xy_m": world_from_body_points(np.stack([xs, ys], -1), *frames.driver_pose[t]),
        f"{prefix}_maps": np.stack([np.where(d.valid[step], p, np.nan) for p in columns]),
        f"{prefix}_ego_corners_m": ego.footprint(t).corners_xy_m(),
        f"{prefix}_observed_corners_m": episode.observed.footprint(t).corners_xy_m(),
        f"{prefix}_ego_xy_m": ego.xy_m[t],
        f"{prefix}_other_kinds": np.array(kinds, dtype=np.int8),
        f"{prefix}_pedestrians_xy_m": np.array(pedestrians).reshape(-1, 2),
        f"{prefix}_vehicle_corners_m": np.array(vehicles).reshape(-1, 4, 2),
    }


def write_figure_data(
    out: Path,
    dut_path: Path,
    clips: Sequence[DutClip],
    estimate: CrosswalkEstimate,
    data: Sequence[PreparedInteraction],
    examples: Sequence[tuple[int, int]],
    maps: dict[tuple[int, int], dict[str, NDArray[np.float64]]],
) -> Path:
    """Write :data:`FIGURE_DATA` into ``out``: everything both DUT figures draw.

    Parameters
    ----------
    data : sequence of PreparedInteraction
        The main placement's interactions.
    examples : sequence of (int, int)
        The Fig. 5 examples (:func:`pick_examples`).
    maps : dict of (interaction, step) -> dict of method -> ndarray
        Each example's held-out maps of every method of :data:`FIG5_METHODS`.
    """
    arrays: Arrays = {
        **_crossing_data(dut_path, clips, estimate, data),
        "n_drivers": np.array(len(data)),
        "n_examples": np.array(len(examples)),
        "settled_rule": np.array(SettledRule().describe()),
        "fig5_methods": np.array(FIG5_METHODS),
    }
    for row, (k, step) in enumerate(examples):
        arrays.update(_example_data(data[k], step, maps[(k, step)], f"example{row}"))
    path = out / FIGURE_DATA
    _write_npz(path, arrays)
    return path


def _write_npz(path: Path, arrays: Arrays) -> None:
    """``np.savez_compressed`` with a fixed member date, so that the same run writes the same bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)
