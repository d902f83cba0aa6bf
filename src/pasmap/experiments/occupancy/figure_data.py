"""What the figures of ``pasmap reproduce occupancy`` show, gathered once and saved beside the tables.

:func:`collect` picks the example frames (Figs. 4-5) and computes everything drawn: maps and
posteriors of the examples, the actionlet centroids and the shown cell's p(a | m), the psi-over-
time curves (Fig. 6), the lead-time curves and the simulator summaries. :func:`save` writes it as
``figure_data.json`` (numbers, text) and ``figure_data.npz`` (arrays); :func:`load` reads it back
for :mod:`pasmap.experiments.occupancy.plots`, which draws from those files only.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pasmap.actionlets import acceleration_mps2
from pasmap.errors import PasmapError
from pasmap.evaluation import TrialScores, normalised_time_curve
from pasmap.evaluation.driver_evidence import TrialEvidence, lead_time_curve
from pasmap.experiments import sim_figures
from pasmap.experiments.occupancy.config import OccupancyExperimentConfig
from pasmap.experiments.scoring import TrialResult
from pasmap.experiments.settled_steps import SettledRule, settled_steps
from pasmap.geometry import world_from_body_points
from pasmap.imputation import PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.sensor_models.empirical import EmpiricalCellModel
from pasmap.trajectory import Episode

__all__ = [
    "FIG6_METHODS",
    "FIGURES",
    "Candidate",
    "JSON_NAME",
    "NPZ_NAME",
    "collect",
    "example_responses",
    "example_step",
    "example_steps_of",
    "fig4_data",
    "fig5_data",
    "fig6_data",
    "lead_time_data",
    "load",
    "pick_example",
    "run_note",
    "save",
]

#: Every PNG drawn from this figure data, in the order drawn (named here, where no matplotlib is
#: imported, so that a process can hand the drawing out by name).
FIGURES = (
    "fig6_similarity_over_time.png",
    "fig5_examples.png",
    "fig4_driver_model.png",
    "sim_speed_profiles.png",
    "sim_peak_deceleration.png",
    "fig_lead_time.png",
)

JSON_NAME = "figure_data.json"
NPZ_NAME = "figure_data.npz"
#: The methods whose psi over time Fig. 6 draws.
FIG6_METHODS = ("standard_grid", "people_as_sensors", "people_as_sensors_calibrated")
#: The examples of Figs. 4-5: title, driver responses wanted (first found wins), acceleration sign.
EXAMPLES = (
    ("driver speeds up", ("speed_up", "ignore"), 1.0),
    ("driver slows down", ("yield", "slow"), -1.0),
)

Example = tuple[Episode, EpisodeFrames, int]


def simulation_data(episodes: list[Episode]) -> dict[str, Any]:
    """What the simulator's figures draw (speed profiles, peak decelerations), from every trial of
    the study: small, so that the trials themselves can be let go once they are mapped."""
    return {
        "sim_speed_profiles": sim_figures.speed_profile_data(episodes),
        "sim_peak_deceleration": sim_figures.peak_deceleration_data(episodes),
    }


def collect(
    config: OccupancyExperimentConfig,
    models: dict[str, PeopleAsSensors],
    test: Sequence[Candidate],
    split: dict[str, list[int]],
    results: Sequence[TrialResult],
    methods: list[str],
    warning: dict[str, float],
    simulated: dict[str, Any],
    load: Callable[[int], Episode],
    example_steps: dict[str, dict[float, tuple[float, int] | None]] | None = None,
) -> dict[str, Any]:
    """Everything the figures draw (plain values and arrays), from the run's models and scores.

    ``test`` are the test trials' :class:`Candidate` records (in the order of ``split["test"]``),
    ``load(j)`` the test trial ``j`` itself (simulated again), ``simulated`` is
    :func:`simulation_data` of every trial. ``example_steps`` (episode id -> acceleration sign ->
    :func:`example_step`), when the test scoring has found them, spares mapping the candidate
    trials again: only the two examples are.
    """
    examples = {}
    for title, responses, sign in EXAMPLES:
        picked = pick_example(test, responses, config.mapping, sign, load, found=_lookup(example_steps, sign))
        if picked is not None:
            examples[title] = picked
    paper, calibrated = models["people_as_sensors"], models["people_as_sensors_calibrated"]
    evidence = [r.evidence for r in results]
    return {
        "note": run_note(config, split),
        "study_note": f"simulated study, seed {config.seed}: {config.n_trials} trials (all of them)",
        "fig4": fig4_data(examples, paper),
        "fig5": fig5_data(examples, paper, config.mapping.inverse_sensor_model, calibrated),
        "fig6": fig6_data(results),
        "lead_time": lead_time_data(evidence, methods, warning, config.max_false_warning_share),
        **simulated,
    }


def run_note(config: OccupancyExperimentConfig, split: dict[str, list[int]]) -> str:
    """What a figure of this run shows: seed and trial counts (a caption line)."""
    return (
        f"simulated study, seed {config.seed}: {config.n_trials} trials ({len(split['train'])} training, "
        f"{len(split['validation'])} validation, {len(split['test'])} test); examples and curves from test trials"
    )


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


def example_responses() -> frozenset[str]:
    """The driver responses some example of Figs. 4-5 asks for."""
    return frozenset(r for _, responses, _ in EXAMPLES for r in responses)


def example_steps_of(
    episode: Episode, frames: EpisodeFrames, window_s: float
) -> dict[float, tuple[float, int] | None] | None:
    """:func:`example_step` of one trial for each acceleration sign of :data:`EXAMPLES`, or None
    when no example could pick this trial (no pedestrian, or a response none asks for)."""
    if not episode.pedestrians or episode.labels.get("driver_response") not in example_responses():
        return None
    return {sign: example_step(episode, frames, sign, window_s) for sign in sorted({s for _, _, s in EXAMPLES})}


@dataclass(frozen=True)
class Candidate:
    """What picking a figure example reads of a trial (:func:`pick_example`): the trial itself is
    loaded (simulated again) only once picked, or when its example step must be found."""

    episode_id: str
    driver_response: str | None
    has_pedestrian: bool

    @classmethod
    def of(cls, episode: Episode) -> Candidate:
        """The candidate record of ``episode``."""
        return cls(episode.episode_id, episode.labels.get("driver_response"), bool(episode.pedestrians))


def _lookup(
    steps: dict[str, dict[float, tuple[float, int] | None]] | None, sign: float
) -> Callable[[Candidate], tuple[float, int] | None] | None:
    if steps is None:
        return None
    return lambda candidate: steps[candidate.episode_id][sign]


def pick_example(
    candidates: Sequence[Candidate],
    responses: tuple[str, ...],
    mapping: MappingConfig,
    accel_sign: float,
    load: Callable[[int], Episode],
    max_candidates: int = 40,
    rule: SettledRule | None = None,
    found: Callable[[Candidate], tuple[float, int] | None] | None = None,
) -> Example | None:
    """A trial whose driver responded as in ``responses``, at its :func:`example_step`.

    ``candidates`` describe the trials (:class:`Candidate`); ``load(j)`` gives trial ``j``. The
    first response with a qualifying trial wins; among its trials (at most ``max_candidates``
    tried) the highest :func:`example_step` score. Deterministic (ties: the earliest). ``found``
    gives a trial's :func:`example_step` when it is already known (then ``rule`` is not used);
    otherwise each candidate is loaded and mapped. Only the picked trial's maps are kept.
    """

    def step_of(j: int) -> tuple[float, int] | None:
        if found is not None:
            return found(candidates[j])
        episode = load(j)
        return example_step(episode, map_episode(episode, mapping), accel_sign, mapping.window.window_s, rule)

    best: tuple[float, int, int] | None = None
    tried = 0
    for wanted in responses:
        for j, candidate in enumerate(candidates):
            if candidate.driver_response != wanted or not candidate.has_pedestrian or tried >= max_candidates:
                continue
            tried += 1
            step = step_of(j)
            if step is not None and (best is None or step[0] > best[0]):
                best = (step[0], j, step[1])
        if best is not None:
            break
    if best is None:
        return None
    episode = load(best[1])
    return episode, map_episode(episode, mapping), best[2]


def _scene(episode: Episode, frames: EpisodeFrames, step: int) -> dict[str, Any]:
    """Where the grid's cell corners, the obstacles, the cars, the pedestrians and the crosswalk lie
    at ``step``, in world coordinates [m]."""
    x0, x1, y0, y1 = frames.geometry.extent_m
    rows, cols = frames.geometry.shape
    xs, ys = np.meshgrid(np.linspace(x0, x1, cols + 1), np.linspace(y0, y1, rows + 1))
    world = world_from_body_points(np.stack([xs, ys], -1), *frames.driver_pose[step])
    cw = episode.crosswalk
    return {
        "corners_x_m": world[..., 0],
        "corners_y_m": world[..., 1],
        "obstacles_xy_m": [np.asarray(rect.corners_xy_m()) for rect in episode.static_obstacles],
        "ego_xy_m": None if episode.ego is None else np.asarray(episode.ego.footprint(step).corners_xy_m()),
        "ego_x_m": None if episode.ego is None else float(episode.ego.xy_m[step, 0]),
        "driver_xy_m": None
        if episode.observed is None
        else np.asarray(episode.observed.footprint(step).corners_xy_m()),
        "pedestrians_xy_m": [np.asarray(p.xy_m[step]) for p in episode.pedestrians if p.present[step]],
        "pedestrians_width_m": [float(p.width_m) for p in episode.pedestrians if p.present[step]],
        "crosswalk_centre_xy_m": np.asarray(cw.center_xy_m),
        "crosswalk_heading_rad": float(cw.line_heading_rad),
    }


def fig5_data(
    examples: dict[str, Example],
    model: PeopleAsSensors,
    ism: InverseSensorModel,
    calibrated: PeopleAsSensors | None = None,
) -> dict[str, Any]:
    """Per example: the scene, the standard grid, the posterior of ``model`` (and ``calibrated``) and
    the truth at its step, and the tracked and true speed and acceleration of its caption."""
    rows = []
    for title, (episode, frames, step) in examples.items():
        one = (frames.features[step : step + 1], frames.cell_states[step : step + 1])
        row = {
            "title": title,
            "episode_id": episode.episode_id,
            "time_s": float(frames.time_s[step]),
            "tracked_speed_mps": float(frames.speed_mps[step]),
            "tracked_accel_mps2": float(frames.features[step, -1]),
            "true_speed_mps": float(episode.observed.speed_mps[step]),
            "true_accel_mps2": float(acceleration_mps2(frames.time_s, episode.observed.speed_mps)[step]),
            "scene": _scene(episode, frames, step),
            "standard_grid": frames.standard_grid(ism)[step],
            "people_as_sensors": model.posterior(*one, ism)[0],
            "calibrated": None if calibrated is None else calibrated.posterior(*one, ism)[0],
            "truth": frames.truth[step].astype(float),
        }
        rows.append(row)
    return {"examples": rows, "has_calibrated": calibrated is not None}


def fig4_data(examples: dict[str, Example], model: PeopleAsSensors) -> dict[str, Any]:
    """The actionlet centroids, and for one example (the slowing driver's, else the first) its
    ground-truth grid and p(a | m) at one of its pedestrian cells (else an occupied cell)."""
    table = model.sensor_model_
    if not isinstance(table, EmpiricalCellModel):
        raise PasmapError("Fig. 4 shows the paper's counted k-means model")
    data: dict[str, Any] = {"k": int(table.n_actions_), "centroids": model.encoder_.centroids(), "example": None}
    example = examples.get("driver slows down") or next(iter(examples.values()), None)
    if example is None:
        return data
    _, frames, step = example
    truth = frames.truth[step]
    static = truth & frames.vehicle_cells[step]
    ped = np.argwhere(truth & ~frames.vehicle_cells[step])
    cell = tuple(int(v) for v in (ped[0] if len(ped) else np.argwhere(truth)[0]))
    x, y = frames.geometry.xy_from_ij(np.array(cell))
    flat = cell[0] * frames.geometry.shape[1] + cell[1]
    data["example"] = {
        # 0 free, 1 occupied by a static obstacle (shelter, building), 2 occupied by a pedestrian
        "kinds": np.where(static, 1, np.where(truth, 2, 0)),
        "extent_m": [float(v) for v in frames.geometry.extent_m],
        "cell": list(cell),
        "cell_xy_m": [float(x), float(y)],
        "resolution_m": float(frames.geometry.resolution_m),
        "time_s": float(frames.time_s[step]),
        "episode_id": frames.episode_id,
        "likelihood": np.exp(table.log_likelihood()[:, flat, :]),
    }
    return data


def fig6_data(results: Sequence[TrialResult]) -> dict[str, Any]:
    """psi over normalised time per method of :data:`FIG6_METHODS` scored: bin centres, mean, sem."""
    curves = {}
    for name in FIG6_METHODS:
        if name not in results[0].psi:
            continue
        centres, mean, sem = normalised_time_curve([TrialScores(r.episode_id, r.psi[name], r.tau) for r in results])
        curves[name] = {"centres": centres, "mean": mean, "sem": sem}
    return {"n_trials": len(results), "curves": curves}


def lead_time_data(
    trials: list[TrialEvidence], methods: list[str], warning: dict[str, float], max_false_share: float = 0.1
) -> dict[str, Any]:
    """Per method: (false-warning shares, mean leads) over thresholds, sorted, and the point at the
    warning threshold. Thresholds: the breakpoints of the false-warning share (just above each
    maximum score of a trial without a hidden pedestrian) and quantiles of all frame scores."""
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
        curves[method] = {
            "false_share": false[order],
            "lead_s": lead[order],
            "at_threshold": np.array([at_false[0], at[0]], dtype=float),
        }
    return {
        "methods": list(methods),
        "max_false_share": float(max_false_share),
        "n_negative": sum(not t.has_hidden_pedestrian for t in trials),
        "n_eligible": sum(t.t_lidar is not None for t in trials),
        "curves": curves,
    }


# --- the two files ------------------------------------------------------------------------------

_ARRAY = "__npz__"


def _split(value: Any, key: str, arrays: dict[str, np.ndarray]) -> Any:
    """``value`` with every array replaced by a reference into ``arrays`` (named by its path)."""
    if isinstance(value, np.ndarray):
        arrays[key] = value
        return {_ARRAY: key}
    if isinstance(value, dict):
        return {str(k): _split(v, f"{key}/{k}" if key else str(k), arrays) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_split(v, f"{key}/{i}" if key else str(i), arrays) for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _join(value: Any, arrays: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {_ARRAY}:
            return arrays[value[_ARRAY]]
        return {k: _join(v, arrays) for k, v in value.items()}
    if isinstance(value, list):
        return [_join(v, arrays) for v in value]
    return value


def save(out: Path, data: dict[str, Any]) -> tuple[Path, Path]:
    """Write ``data`` as ``figure_data.json`` and ``figure_data.npz`` (no pickle) into ``out``."""
    arrays: dict[str, np.ndarray] = {}
    plain = _split(data, "", arrays)
    json_path, npz_path = Path(out) / JSON_NAME, Path(out) / NPZ_NAME
    json_path.write_text(json.dumps(plain, indent=1) + "\n", encoding="utf-8")
    np.savez_compressed(npz_path, **arrays)  # type: ignore[arg-type]
    return json_path, npz_path


def load(results_dir: Path) -> dict[str, Any]:
    """The figure data saved in ``results_dir`` by ``pasmap reproduce occupancy``.

    Raises
    ------
    PasmapError
        When ``results_dir`` lacks ``figure_data.json`` or ``figure_data.npz``.
    """
    paths = [Path(results_dir) / name for name in (JSON_NAME, NPZ_NAME)]
    for path in paths:
        if not path.is_file():
            raise PasmapError(
                f"{results_dir} has no {path.name}: it is written by `pasmap reproduce occupancy --out {results_dir}`"
            )
    plain = json.loads(paths[0].read_text(encoding="utf-8"))
    with np.load(paths[1], allow_pickle=False) as arrays:
        return dict(_join(plain, {name: arrays[name] for name in arrays.files}))
