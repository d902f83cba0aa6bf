"""The online mapper on the simulator: ``pasmap reproduce online`` and the pieces replays share.

Compares, on the same test trials, the one-shot single-driver mapper (the batch method frame by
frame, the reference) with memory over time ("filtered"), with every tracked car as a sensor
("all drivers") and with the Dempster-Shafer rule instead of the log-odds sum, by the
driver-evidence scores (:mod:`pasmap.evaluation.driver_evidence`): the world map of
each method is read at the observed driver's grid cells (true pose), where the batch pipeline
scores, so the pedestrian cells, truth and lidar sightings are exactly the batch ones.
Warning thresholds are fixed on validation trials; intervals are paired bootstraps over test trials.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import (
    TrialEvidence,
    calibrate_thresholds,
    driver_evidence_block,
)
from pasmap.experiments.argtypes import int_in_range
from pasmap.experiments.evidence_report import driver_evidence_markdown
from pasmap.experiments.io import ensure_out_dir, report_written, write_json
from pasmap.experiments.scoring import evidence_of_frames
from pasmap.experiments.simstudy import check_simulated_k, check_simulated_split
from pasmap.geometry import world_from_body_points
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState
from pasmap.online import MapEstimate, MapperConfig, OcclusionMapper, frames_from_episode
from pasmap.online.resample import sample_world
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study
from pasmap.splits import split_by_trial
from pasmap.trajectory import Episode
from pasmap.variants import VARIANTS

__all__ = [
    "METHODS",
    "OnlineExperimentConfig",
    "driver_frame_probability",
    "fit_model",
    "run",
    "run_from_args",
    "run_mapper",
    "study_config",
    "with_world_cell_states",
]

#: Online mapper variants compared (name -> MapperConfig options); the first is the reference.
METHODS: dict[str, dict[str, Any]] = {
    "one_shot_one_driver": {"mode": "one_shot", "max_drivers": 1},
    "filtered_one_driver": {"mode": "filtered", "max_drivers": 1},
    "one_shot_all_drivers": {"mode": "one_shot"},
    "filtered_all_drivers": {"mode": "filtered"},
    "filtered_all_drivers_dempster_shafer": {"mode": "filtered", "fusion": "dempster_shafer"},
}
REFERENCE = "one_shot_one_driver"
#: Most extra cars of one kind (queued ahead, left lane) a scene takes (:class:`pasmap.sim.TrafficConfig`).
MAX_CARS = 5
#: argparse type of ``--lead-cars`` / ``--left-lane-cars``.
cars = int_in_range(0, MAX_CARS)


@dataclass(frozen=True)
class OnlineExperimentConfig:
    """Every parameter of ``pasmap reproduce online`` (written to ``config.json``).

    Attributes
    ----------
    n_trials : int
        Simulated trials (split by trial within each subject).
    seed : int
    train_fraction, validation_fraction : float
        Shares of trials that fit the model and fix the warning thresholds; the rest are tests.
    variant : str
        Imputation options (a name of :data:`pasmap.variants.VARIANTS`).
    n_actions : int
        Actionlets k.
    lead_cars, left_lane_cars : int
        Extra human-driven cars per trial (a queue ahead of the observed car, cars in the left
        lane), when the simulator offers traffic; 0 and 0 gives the paper's one-driver scenes.
    mapping : MappingConfig
        Grid, lidar, tracker, feature window (the batch pipeline's; truth comes from it).
    n_boot : int
        Bootstrap resamples.
    """

    n_trials: int = 150
    seed: int = 0
    train_fraction: float = 0.3
    validation_fraction: float = 0.2
    variant: str = "people_as_sensors_calibrated"
    n_actions: int = 10
    lead_cars: int = 1
    left_lane_cars: int = 1
    mapping: MappingConfig = field(default_factory=MappingConfig)
    n_boot: int = 1000

    def __post_init__(self) -> None:
        if self.n_trials < 10:
            raise PasmapError(f"--trials must be at least 10, got {self.n_trials}")
        if not (
            0 < self.train_fraction < 1
            and 0 < self.validation_fraction < 1
            and self.train_fraction + self.validation_fraction < 1
        ):
            raise PasmapError("train and validation fractions must lie in (0, 1) and leave test trials")
        for option, value in (("--lead-cars", self.lead_cars), ("--left-lane-cars", self.left_lane_cars)):
            if not 0 <= value <= MAX_CARS:
                raise PasmapError(f"{option} must lie in [0, {MAX_CARS}], got {value}")
        if self.variant not in VARIANTS:
            raise PasmapError(f"unknown variant {self.variant!r}; one of {sorted(VARIANTS)}")


def study_config(n_trials: int, lead_cars: int = 0, left_lane_cars: int = 0) -> tuple[StudyConfig, bool]:
    """The simulated study, with extra cars when the simulator supports traffic.

    Returns the configuration and whether it has several drivers.
    """
    if lead_cars == 0 and left_lane_cars == 0:
        return StudyConfig(n_trials=n_trials), False
    try:
        from pasmap.sim import TrafficConfig  # type: ignore[attr-defined]
    except ImportError:
        return StudyConfig(n_trials=n_trials), False
    traffic = TrafficConfig(n_lead_cars=lead_cars, n_left_lane_cars=left_lane_cars)
    return StudyConfig(n_trials=n_trials, traffic=traffic), True  # type: ignore[call-arg]


def fit_model(frames: list[EpisodeFrames], variant: str, n_actions: int, seed_value: int) -> PeopleAsSensors:
    """Fit the people-as-sensors model on the valid steps of mapped training trials."""
    x = np.concatenate([f.features[f.valid_step] for f in frames])
    y = np.concatenate([f.truth[f.valid_step] for f in frames])
    if x.shape[0] < n_actions:
        raise PasmapError(
            f"--k {n_actions}: only {x.shape[0]} training frames for {n_actions} actionlets; use more --trials"
        )
    options = ImputationConfig(n_actions=n_actions, random_state=seed_value, **VARIANTS[variant])  # type: ignore[arg-type]
    return PeopleAsSensors(options).fit(x, y)


def run_mapper(model: PeopleAsSensors, config: MapperConfig, frames: list[Any]) -> tuple[list[MapEstimate], float]:
    """Every estimate of one frame sequence, and the update rate [frames per second, wall clock]."""
    mapper = OcclusionMapper(model, config)
    start = time.perf_counter()
    estimates = [mapper.update(frame) for frame in frames]
    elapsed = time.perf_counter() - start
    return estimates, len(frames) / elapsed if elapsed > 0 else float("inf")


def driver_frame_probability(
    estimates: list[MapEstimate], batch: EpisodeFrames, which: str = "fused"
) -> NDArray[np.float64]:
    """A method's world map read at the observed driver's grid cells, valid steps only: (n, rows, cols).

    World cells are sampled at the driver-frame cell centres placed at the driver's true pose
    (where the batch pipeline scores); cells outside the world grid read 0.5.
    """
    steps = np.flatnonzero(batch.valid_step)
    centres = batch.geometry.cell_centers_xy_m()
    out = np.empty((steps.size, *batch.geometry.shape))
    for k, step in enumerate(steps):
        x, y, h = batch.driver_pose[step]
        points = world_from_body_points(centres, x, y, h)
        estimate = estimates[step]
        values = estimate.probability if which == "fused" else estimate.standard
        out[k] = sample_world(values, estimate.geometry, points, fill=0.5)
    return out


def with_world_cell_states(estimates: list[MapEstimate], batch: EpisodeFrames) -> EpisodeFrames:
    """``batch`` with its cell states replaced by the mapper's world cell states at the driver's cells.

    Pedestrian cells are then the cells the *mapper* counts as hidden (nearest world cell to each
    driver-frame cell centre), the same for every method; the truth, the vehicle cells and the
    lidar sightings stay the batch pipeline's. Without this a driver cell hidden in the batch scan
    could read a world cell the ego sees (a return at 0.9), which is not driver evidence.
    """
    centres = batch.geometry.cell_centers_xy_m()
    states = batch.cell_states.copy()
    for step in np.flatnonzero(batch.valid_step):
        x, y, h = batch.driver_pose[step]
        points = world_from_body_points(centres, x, y, h)
        estimate = estimates[step]
        states[step] = sample_world(
            estimate.cell_states.astype(float), estimate.geometry, points, fill=float(CellState.UNKNOWN)
        )
    return replace(batch, cell_states=states)


def evaluate_trial(
    episode: Episode, model: PeopleAsSensors, mapping: MappingConfig, methods: dict[str, MapperConfig]
) -> tuple[TrialEvidence, dict[str, float], int]:
    """Driver-evidence record of one trial under every method; update rates; number of cars seen as drivers."""
    batch = map_episode(episode, mapping)
    frames = list(frames_from_episode(episode, mapping.lidar, tracker=mapping.tracker))
    probabilities: dict[str, NDArray[np.float64]] = {}
    rates: dict[str, float] = {}
    n_drivers = 0
    for name, config in methods.items():
        estimates, rates[name] = run_mapper(model, config, frames)
        probabilities[name] = driver_frame_probability(estimates, batch)
        n_drivers = max(n_drivers, max((len(e.drivers) for e in estimates), default=0))
    # The ego-only grid is the same under every method: read it from the last one.
    probabilities["standard_grid"] = driver_frame_probability(estimates, batch, which="standard")
    scored = with_world_cell_states(estimates, batch)
    return evidence_of_frames(scored, {}, mapping, probabilities=probabilities), rates, n_drivers


def _mapper_configs(mapping: MappingConfig) -> dict[str, MapperConfig]:
    base = MapperConfig(
        lidar=mapping.lidar,
        inverse_sensor_model=mapping.inverse_sensor_model,
        driver_grid=mapping.grid,
        window=mapping.window,
    )
    return {name: replace(base, **options) for name, options in METHODS.items()}


def run(config: OnlineExperimentConfig, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run the comparison and write ``online.json``, ``online.md`` and ``config.json`` to ``out_dir``."""
    out = ensure_out_dir(out_dir)
    study, several = study_config(config.n_trials, config.lead_cars, config.left_lane_cars)
    episodes = simulate_study(study, seed=config.seed, progress=progress)
    split = split_by_trial([e.group for e in episodes], config.train_fraction, config.validation_fraction, config.seed)
    if not split["test"] or not split["validation"]:
        raise PasmapError(f"{config.n_trials} trials leave no validation or test trials; use more --trials")
    training = [
        map_episode(episodes[i], config.mapping)
        for i in tqdm(split["train"], desc="mapping training trials", disable=not progress, file=sys.stderr)
    ]
    model = fit_model(training, config.variant, config.n_actions, config.seed)
    methods = _mapper_configs(config.mapping)
    names = [*methods, "standard_grid"]
    records: dict[str, list[TrialEvidence]] = {"validation": [], "test": []}
    rates: dict[str, list[float]] = {name: [] for name in methods}
    most_drivers = 0
    for part in ("validation", "test"):
        for i in tqdm(split[part], desc=f"online {part} trials", disable=not progress, file=sys.stderr):
            record, rate, n_drivers = evaluate_trial(episodes[i], model, config.mapping, methods)
            records[part].append(record)
            most_drivers = max(most_drivers, n_drivers)
            for name, value in rate.items():
                rates[name].append(value)
    thresholds = calibrate_thresholds(records["validation"], names)
    block = driver_evidence_block(records["test"], names, REFERENCE, thresholds, n_boot=config.n_boot, seed=config.seed)
    table = {
        "driver_evidence": block,
        "several_drivers_in_scenes": several,
        "most_drivers_in_a_frame": most_drivers,
        "update_rate_fps_median": {name: float(np.median(v)) for name, v in rates.items()},
        "n_trials": {part: len(idx) for part, idx in split.items()},
        "methods": METHODS,
    }
    write_json(out / "online.json", table)
    write_json(out / "config.json", asdict(config))
    note = (
        f"Scenes with several human-driven cars: {'yes' if several else 'no (the simulator offers no traffic here)'}; "
        f"at most {most_drivers} cars acted as sensors in one frame.\n"
    )
    (out / "online.md").write_text(
        "# Online mapper: one shot vs memory, one driver vs several, log-odds sum vs Dempster-Shafer\n\n"
        + note
        + "\n"
        + driver_evidence_markdown(block, "Driver evidence of the online variants")
        + "\n",
        encoding="utf-8",
    )
    return table


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce online``."""
    config = OnlineExperimentConfig(
        n_trials=args.trials,
        seed=args.seed,
        n_actions=args.k,
        lead_cars=args.lead_cars,
        left_lane_cars=args.left_lane_cars,
    )
    sizes = check_simulated_split(config.n_trials, config.train_fraction, config.validation_fraction, config.seed)
    check_simulated_k(config.n_actions, sizes["train"], config.n_trials)
    table = run(config, args.out, progress=not args.no_progress)
    block = table["driver_evidence"]
    for name, m in block["methods"].items():
        print(f"{name:40s} frame AP {m['frame_ap']:.3f}  lead mean {m['lead_time_s_mean']:.2f} s")
    report_written(args.out)
    return 0
