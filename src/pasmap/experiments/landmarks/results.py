"""Result types of Case 2 shared by the runner, the report and the plots (only the record types below them).

The plots take these plain containers (arrays, names, edges) and never a model or a runner type, so
that nothing in :mod:`pasmap.experiments.landmarks` imports in a circle. :class:`FigureData` is saved
beside the tables (``figure_data.json`` and ``figure_data.npz``, no pickle), so that the figures can be
redrawn from a results folder alone.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pasmap.datasets.jaad.records import VehicleAction
from pasmap.errors import PasmapError

__all__ = [
    "ACTIONS",
    "CONTEXT_NAMES",
    "FIGURE_DATA_JSON",
    "FIGURE_DATA_NPZ",
    "PAPER_TABLE2",
    "FigureData",
    "Scores",
    "read_figure_data",
    "write_figure_data",
]

#: The figures' names, edges and note (:func:`write_figure_data`).
FIGURE_DATA_JSON = "figure_data.json"
#: The figures' posteriors (:func:`write_figure_data`).
FIGURE_DATA_NPZ = "figure_data.npz"

#: The camera car's actions, in the row order of the paper's Table II (``VehicleAction`` codes).
ACTIONS: tuple[str, ...] = tuple(a.name.lower() for a in VehicleAction)
#: Paper Table II: (uniform prior, our work, improvement ratio) per action.
PAPER_TABLE2: dict[str, tuple[float, float, float]] = {
    "moving_fast": (0.064, 0.002, -0.963),
    "moving_slow": (0.064, 0.027, -0.569),
    "accelerating": (0.064, 0.067, 0.049),
    "decelerating": (0.064, 0.080, 0.242),
    "stopped": (0.064, 0.257, 3.040),
}
#: Traffic context columns (JAAD ``annotations_traffic``), all observable by the ego car.
CONTEXT_NAMES: tuple[str, ...] = (
    "ped_crossing",
    "ped_sign",
    "stop_sign",
    "traffic_light_red",
    "traffic_light_green",
    "off_street",
)


@dataclass(frozen=True, eq=False)
class Scores:
    """Per test sample: its action code and the posterior's and the prior's mass at its truth.

    Attributes
    ----------
    action : ndarray of int, shape (n,)
    soft, soft_prior : ndarray of shape (n,)
        Scores with the Gaussian (soft) ground truth.
    hard, hard_prior : ndarray of shape (n,)
        Scores with the one-hot (hard) ground truth.
    """

    action: NDArray[np.int64]
    soft: NDArray[np.float64]
    soft_prior: NDArray[np.float64]
    hard: NDArray[np.float64]
    hard_prior: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class FigureData:
    """Everything the Case 2 figures draw, as plain arrays.

    Attributes
    ----------
    x_edges_m, z_edges_m : tuple of float
        Grid edges [m] (lateral, forward).
    stopped : dict of str to ndarray of shape (n_cells,)
        Posteriors for a stopped camera car, by panel title (prior, linear, extended), in order.
    example_xz_m : ndarray of shape (2,) or None
        A typical stopped test sample's position estimate [m].
    by_action : tuple of (str, ndarray, ndarray)
        Per action: its name, the linear and the extended model's posterior over cells.
    samples : str
        The sample selection (``boxes`` or ``nearest``), for the titles.
    note : str
        Which data and split the models come from, added under each title.
    """

    x_edges_m: tuple[float, ...]
    z_edges_m: tuple[float, ...]
    stopped: dict[str, NDArray[np.float64]]
    example_xz_m: NDArray[np.float64] | None
    by_action: tuple[tuple[str, NDArray[np.float64], NDArray[np.float64]], ...]
    samples: str = "boxes"
    note: str = ""


def write_figure_data(data: FigureData, out_dir: Path) -> list[Path]:
    """Save ``data`` as ``figure_data.json`` (names, edges, note) and ``figure_data.npz`` (posteriors).

    Parameters
    ----------
    data : FigureData
    out_dir : Path
        An existing folder (the results folder).

    Returns
    -------
    list of Path
        The two files.
    """
    arrays = {
        "stopped": np.stack(list(data.stopped.values())),
        "by_action_linear": np.stack([linear for _, linear, _ in data.by_action]),
        "by_action_extended": np.stack([extended for _, _, extended in data.by_action]),
    }
    if data.example_xz_m is not None:
        arrays["example_xz_m"] = np.asarray(data.example_xz_m)
    record = {
        "x_edges_m": [float(x) for x in data.x_edges_m],
        "z_edges_m": [float(z) for z in data.z_edges_m],
        "stopped_titles": list(data.stopped),
        "actions": [name for name, _, _ in data.by_action],
        "has_example": data.example_xz_m is not None,
        "samples": data.samples,
        "note": data.note,
    }
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as allow_pickle
    npz, text = Path(out_dir) / FIGURE_DATA_NPZ, Path(out_dir) / FIGURE_DATA_JSON
    npz.write_bytes(buffer.getvalue())
    text.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return [text, npz]


def read_figure_data(results_dir: Path) -> FigureData:
    """Read what :func:`write_figure_data` wrote into ``results_dir``.

    Raises
    ------
    PasmapError
        When a file is missing or damaged (naming the file and the command that writes it).
    """
    folder = Path(results_dir)
    for name in (FIGURE_DATA_JSON, FIGURE_DATA_NPZ):
        if not (folder / name).is_file():
            raise PasmapError(
                f"{folder / name} is missing; `pasmap reproduce landmarks --jaad PATH --out {folder}` writes it"
            )
    try:
        record = json.loads((folder / FIGURE_DATA_JSON).read_text(encoding="utf-8"))
        with np.load(folder / FIGURE_DATA_NPZ, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
        stopped = dict(zip(record["stopped_titles"], arrays["stopped"], strict=True))
        by_action = tuple(zip(record["actions"], arrays["by_action_linear"], arrays["by_action_extended"], strict=True))
        example = arrays["example_xz_m"] if record["has_example"] else None
        return FigureData(
            x_edges_m=tuple(record["x_edges_m"]),
            z_edges_m=tuple(record["z_edges_m"]),
            stopped=stopped,
            example_xz_m=example,
            by_action=by_action,
            samples=record["samples"],
            note=record["note"],
        )
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as error:
        raise PasmapError(
            f"{folder}: figure data cannot be read ({error}); rerun `pasmap reproduce landmarks`"
        ) from error
