"""``pasmap reproduce driving``: the ego drives on the maps, measured for safety and time.

1. Simulate the study and split it by trial within each subject.
2. Open loop, training trials: fit the sensor models on the pedestrian layer (``map_prior``:
   calibrated, distance only; ``people_as_sensors``: calibrated, all features; the candidates
   for ``best``). ``best`` is the candidate with the highest frame AP on the validation trials
   (open loop), as ``reproduce sensor-models`` chooses.
3. Closed loop, validation and test trials: every policy drives every trial (paired), the map
   policies once per tau. The tasks run on the task engine of :mod:`pasmap.experiments.engine`.
4. tau per map policy, on validation trials only: the fastest setting with no collision and a
   near-miss rate no higher than ``phantom``'s; then the test trials are scored at that tau.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from pasmap.errors import PasmapError
from pasmap.experiments.driving import report
from pasmap.experiments.driving.config import MAP_POLICIES, DrivingConfig
from pasmap.experiments.driving.fitting import fit_models, stack_training
from pasmap.experiments.driving.metrics import trial_metrics
from pasmap.experiments.driving.policies import make_policy, mapper_config_for, policy_settings
from pasmap.experiments.engine import run_tasks
from pasmap.experiments.io import ensure_out_dir, write_json
from pasmap.imputation import PeopleAsSensors
from pasmap.online import MapperConfig
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.planning import PlannerConfig
from pasmap.sim import StudyConfig, simulate_study
from pasmap.sim.closed_loop import ClosedLoopConfig, TrialSetup, simulate_closed_loop, trial_setups
from pasmap.splits import split_by_trial
from pasmap.trajectory import Episode

__all__ = ["run", "study_of"]


def study_of(config: DrivingConfig) -> StudyConfig:
    """The simulated study of the driving experiment (the default street and drivers, a longer timeout)."""
    return StudyConfig(n_trials=config.n_trials, max_duration_s=config.max_duration_s)


# --- tasks ------------------------------------------------------------------------------------


def _map_chunk(episodes: list[Episode], mapping: MappingConfig) -> list[EpisodeFrames]:
    return [map_episode(e, mapping) for e in episodes]


@dataclass(frozen=True)
class _LoopShared:
    study: StudyConfig
    models: dict[str, PeopleAsSensors]
    mapper: MapperConfig
    planner: PlannerConfig
    loop: ClosedLoopConfig
    settings: tuple[tuple[str, float | None], ...]


def _drive_chunk(setups: list[TrialSetup], shared: _LoopShared) -> list[dict[str, Any]]:
    """Every setting on every trial of the chunk: one metrics row per (trial, setting)."""
    rows = []
    for setup in setups:
        for policy, tau in shared.settings:
            ego = make_policy(policy, tau, shared.models, shared.mapper, shared.planner)
            started = time.perf_counter()
            trial = simulate_closed_loop(shared.study, setup, ego, shared.loop)
            wall = time.perf_counter() - started
            row = trial_metrics(trial, shared.study.max_duration_s)
            row.update(policy=policy, tau=tau, trial=setup.index, steps=int(trial.time_s.size), wall_s=wall)
            rows.append(row)
    return rows


def run(config: DrivingConfig, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run the study; write ``driving.json``, ``driving.md``, ``fig_safety_efficiency.png``, the models."""
    out = ensure_out_dir(out_dir)
    timings: dict[str, float] = {}
    started = t = time.perf_counter()
    engine: dict[str, Any] = {"scheduler": config.scheduler, "workers": config.workers, "progress": progress}
    study = study_of(config)
    episodes = simulate_study(study, seed=config.seed, progress=progress)
    split = split_by_trial([e.group for e in episodes], config.train_fraction, config.validation_fraction, config.seed)
    if not split["validation"] or not split["test"]:
        raise PasmapError(f"--trials {config.n_trials} leaves no validation or test trials; use more")
    mapping = MappingConfig()
    fit_episodes = [episodes[i] for i in split["train"] + split["validation"]]
    chunks = [fit_episodes[i : i + 8] for i in range(0, len(fit_episodes), 8)]
    frames = [
        f
        for chunk in run_tasks(_map_chunk, chunks, mapping, desc="mapping train/validation (open loop)", **engine)
        for f in chunk
    ]  # type: ignore[arg-type]
    n_train = len(split["train"])
    stacked = stack_training(frames[:n_train])
    validation_frames = frames[n_train:]
    del episodes, frames
    timings["map_open_loop_s"] = time.perf_counter() - t

    t = time.perf_counter()
    fitted = fit_models(config, stacked, validation_frames, mapping)
    models, best_is_pas = fitted.models, fitted.best_is_people_as_sensors
    timings["fit_and_select_s"] = time.perf_counter() - t
    del stacked, validation_frames

    t = time.perf_counter()
    settings = policy_settings(config, best_is_pas)
    mapper = mapper_config_for(mapping)
    loop = replace(config.loop, lidar=mapping.lidar, tracker=mapping.tracker or config.loop.tracker)
    shared = _LoopShared(study, models, mapper, config.planner, loop, tuple(settings))
    setups = trial_setups(study, config.seed)
    driven = sorted(split["validation"] + split["test"])
    tasks = [
        [setups[i] for i in driven[j : j + config.trials_per_task]]
        for j in range(0, len(driven), config.trials_per_task)
    ]
    rows = [r for chunk in run_tasks(_drive_chunk, tasks, shared, desc="closed-loop trials", **engine) for r in chunk]  # type: ignore[arg-type]
    if best_is_pas:
        rows += [{**r, "policy": "best"} for r in rows if r["policy"] == "people_as_sensors"]
    timings["closed_loop_s"] = time.perf_counter() - t
    steps = sum(r["steps"] for r in rows if r["policy"] != "best" or not best_is_pas)
    wall = sum(r["wall_s"] for r in rows if r["policy"] != "best" or not best_is_pas)
    timings["closed_loop_steps"] = float(steps)
    timings["closed_loop_steps_per_s_per_worker"] = steps / wall if wall > 0 else float("nan")

    table = report.build_table(config, rows, split, fitted.candidates, fitted.chosen, best_is_pas)
    write_json(out / "driving.json", table)
    (out / "driving.md").write_text(report.driving_markdown(table), encoding="utf-8")
    from pasmap.experiments.driving import plots

    plots.redraw(out, out)
    _save_models(out, models, table, config)
    write_json(out / "config.json", {"experiment": "driving", **asdict(config)})
    timings["total_s"] = time.perf_counter() - started
    write_json(out / "timings.json", {k: round(v, 3) for k, v in timings.items()})
    return table


def _save_models(out: Path, models: dict[str, PeopleAsSensors], table: dict[str, Any], config: DrivingConfig) -> None:
    """Each map policy's model with its tau, for ``pasmap replay --closed-loop``."""
    mapping = MappingConfig()
    for policy in MAP_POLICIES:
        extra = {
            "fitted_on": "pasmap simulator (driving study)",
            "policy": policy,
            "tau": table["policies"][policy]["tau"],
            "study": {"n_trials": config.n_trials, "seed": config.seed, "max_duration_s": config.max_duration_s},
            "split": table["split"],
            "mapping": {"grid": asdict(mapping.grid), "window": asdict(mapping.window)},
        }
        models[policy].save(out / "models" / policy, extra=extra)
