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

import numpy as np
from threadpoolctl import threadpool_limits

from pasmap.errors import PasmapError
from pasmap.evaluation.bootstrap import mean_interval, paired_difference, wilson_interval
from pasmap.evaluation.driver_evidence import (
    average_precision_from_histograms,
    score_histograms,
    trial_evidence,
)
from pasmap.experiments.driving.config import MAP_POLICIES, PHANTOM_TAU, REFERENCE, DrivingConfig
from pasmap.experiments.driving.metrics import trial_metrics
from pasmap.experiments.driving.policies import MapPolicy, OraclePolicy
from pasmap.experiments.engine import run_tasks
from pasmap.experiments.io import ensure_out_dir, write_json
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState
from pasmap.online import MapperConfig
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.planning import PlannerConfig
from pasmap.sim import StudyConfig, simulate_study
from pasmap.sim.closed_loop import (
    ClosedLoopConfig,
    EgoPolicy,
    TrialSetup,
    simulate_closed_loop,
    trial_setups,
)
from pasmap.splits import split_by_trial
from pasmap.trajectory import Episode
from pasmap.variants import ModelSpec, estimator_config

__all__ = ["PAIRED", "make_policy", "policy_settings", "run", "study_of"]

#: Paired time-lost differences reported (policy minus policy).
PAIRED = (("people_as_sensors", "phantom"), ("people_as_sensors", "map_prior"), ("best", "map_prior"))


def study_of(config: DrivingConfig) -> StudyConfig:
    """The simulated study of the driving experiment (the default street and drivers, a longer timeout)."""
    return StudyConfig(n_trials=config.n_trials, max_duration_s=config.max_duration_s)


def mapper_config_for(mapping: MappingConfig) -> MapperConfig:
    """The online mapper: filtered, log-odds sum, every tracked car a sensor (its defaults)."""
    return MapperConfig(
        lidar=mapping.lidar,
        inverse_sensor_model=mapping.inverse_sensor_model,
        driver_grid=mapping.grid,
        window=mapping.window,
    )


def make_policy(
    policy: str,
    tau: float | None,
    models: dict[str, PeopleAsSensors],
    mapper: MapperConfig,
    planner: PlannerConfig,
    record: bool = False,
) -> EgoPolicy:
    """The ego policy ``policy`` at risk threshold ``tau`` (None for the policies without one)."""
    if policy == "oracle":
        return OraclePolicy(planner, record=record)
    if policy == "ignore_occlusions":
        return MapPolicy(models["people_as_sensors"], mapper, replace(planner, hidden_rule="free"), record=record)
    if policy == "phantom":
        return MapPolicy(
            models["people_as_sensors"],
            mapper,
            replace(planner, hidden_rule="phantom", risk_threshold=PHANTOM_TAU),
            record=record,
        )
    if policy in MAP_POLICIES:
        if tau is None:
            raise PasmapError(f"policy {policy} needs a risk threshold")
        return MapPolicy(models[policy], mapper, replace(planner, hidden_rule="map", risk_threshold=tau), record=record)
    raise PasmapError(f"unknown policy {policy!r}")


def policy_settings(config: DrivingConfig, best_is_people_as_sensors: bool) -> list[tuple[str, float | None]]:
    """Every (policy, tau) that drives each closed-loop trial (``best`` is not rerun when it is ``people_as_sensors``)."""
    settings: list[tuple[str, float | None]] = [("oracle", None), ("ignore_occlusions", None), ("phantom", PHANTOM_TAU)]
    for policy in MAP_POLICIES:
        if policy == "best" and best_is_people_as_sensors:
            continue
        settings += [(policy, tau) for tau in config.taus]
    return settings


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


# --- models -----------------------------------------------------------------------------------


def _stack(frames: list[EpisodeFrames]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    feats, peds, states = [], [], []
    for f in frames:
        steps = np.flatnonzero(f.valid_step)
        feats.append(f.features[steps])
        peds.append(f.truth[steps] & ~f.vehicle_cells[steps])
        states.append(f.cell_states[steps])
    return np.concatenate(feats), np.concatenate(peds), np.concatenate(states)


def _fit(options: ImputationConfig, stacked: tuple[np.ndarray, np.ndarray, np.ndarray]) -> PeopleAsSensors:
    x, y, states = stacked
    if x.shape[0] < max(options.n_actions, 2):
        raise PasmapError(f"only {x.shape[0]} training frames for {options.n_actions} actionlets; use more --trials")
    with threadpool_limits(limits=1):  # as the engine's tasks: the same sums whatever the machine
        return PeopleAsSensors(options).fit(x, y, cell_states=states)


def _frame_ap(model: PeopleAsSensors, frames: list[EpisodeFrames], mapping: MappingConfig) -> float:
    """Validation frame AP of a model (pooled frames), the selection score of ``reproduce sensor-models``."""
    hist = None
    for f in frames:
        steps = np.flatnonzero(f.valid_step)
        if not steps.size:
            continue
        with threadpool_limits(limits=1):
            prob = model.posterior(f.features[steps], f.cell_states[steps], mapping.inverse_sensor_model)
        record = trial_evidence(
            f.episode_id,
            f.group,
            f.time_s[steps],
            f.truth[steps],
            f.cell_states[steps] == CellState.UNKNOWN,
            f.vehicle_cells[steps],
            f.pedestrian_hidden_each[steps],
            f.pedestrian_seen_each[steps],
            {"m": prob},
        )
        h = score_histograms(record.frame_score["m"], record.frame_positive)
        hist = h if hist is None else hist + h
    return float(average_precision_from_histograms(hist)) if hist is not None else float("nan")


def _calibrated(seed: int, n_actions: int, feature_set: str) -> ImputationConfig:
    return ImputationConfig(
        n_actions=n_actions, fuse_cells="hidden", hidden_prior="base_rate", feature_set=feature_set, random_state=seed
    )  # type: ignore[arg-type]


# --- selection and summaries ------------------------------------------------------------------


def _rows_of(rows: list[dict[str, Any]], policy: str, tau: float | None, trials: list[int]) -> list[dict[str, Any]]:
    by_trial = {r["trial"]: r for r in rows if r["policy"] == policy and r["tau"] == tau}
    return [by_trial[i] for i in trials]


def _rate(rows: list[dict[str, Any]], key: str) -> float:
    return sum(bool(r[key]) for r in rows) / len(rows) if rows else float("nan")


def choose_tau(
    rows: list[dict[str, Any]], policy: str, taus: tuple[float, ...], trials: list[int], reference_near_miss: float
) -> tuple[float, str, list[dict[str, Any]]]:
    """tau of ``policy`` on the validation ``trials``: fastest with no collision and a near-miss rate <= the reference.

    Without such a tau: the fewest collisions, then near misses, then the fastest ("fallback").
    Ties go to the smaller (more cautious) tau. Returns tau, how it was chosen, and the grid.
    """
    grid = []
    for tau in taus:
        mine = _rows_of(rows, policy, tau, trials)
        grid.append(
            {
                "tau": tau,
                "collisions": sum(r["collision"] for r in mine),
                "near_miss_rate": _rate(mine, "near_miss"),
                "mean_time_to_pass_s": float(np.mean([r["time_to_pass_s"] for r in mine])),
            }
        )
    eligible = [g for g in grid if g["collisions"] == 0 and g["near_miss_rate"] <= reference_near_miss + 1e-12]
    if eligible:
        best = min(eligible, key=lambda g: (round(g["mean_time_to_pass_s"], 9), g["tau"]))
        return float(best["tau"]), "fastest with no collision and near misses <= phantom", grid
    best = min(
        grid,
        key=lambda g: (g["collisions"], round(g["near_miss_rate"], 12), round(g["mean_time_to_pass_s"], 9), g["tau"]),
    )
    return float(best["tau"]), "fallback: no tau met the rule; fewest collisions, then near misses, then fastest", grid


def summarise(rows: list[dict[str, Any]], reference: list[dict[str, Any]], n_boot: int, seed: int) -> dict[str, Any]:
    """Rates with Wilson intervals, mean time lost against the reference with a bootstrap interval."""
    n = len(rows)
    out: dict[str, Any] = {"n_trials": n}
    for key, name in (
        ("collision", "collision"),
        ("near_miss", "near_miss"),
        ("hard_brake", "hard_brake"),
        ("timed_out", "timeout"),
    ):
        k = sum(bool(r[key]) for r in rows)
        lo, hi = wilson_interval(k, n)
        out[f"{name}_count"] = k
        out[f"{name}_rate"] = k / n if n else float("nan")
        out[f"{name}_rate_ci95"] = [lo, hi]
    lost = [r["time_to_pass_s"] - q["time_to_pass_s"] for r, q in zip(rows, reference, strict=True)]
    mean, lo, hi = mean_interval(lost, n_boot, seed)
    out["time_lost_s_mean"], out["time_lost_s_ci95"] = mean, [lo, hi]
    out["time_to_pass_s_mean"] = float(np.mean([r["time_to_pass_s"] for r in rows]))
    out["peak_jerk_mps3_mean"] = float(np.mean([r["peak_jerk_mps3"] for r in rows]))
    distances = [r["min_distance_m"] for r in rows if r["min_distance_m"] is not None]
    out["min_distance_m_median"] = float(np.median(distances)) if distances else None
    ttcs = [r["min_ttc_s"] for r in rows if r["min_ttc_s"] is not None]
    out["min_ttc_s_median"] = float(np.median(ttcs)) if ttcs else None
    out["trials_with_in_path_ttc"] = len(ttcs)
    return out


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
    stacked = _stack(frames[:n_train])
    validation_frames = frames[n_train:]
    del episodes, frames
    timings["map_open_loop_s"] = time.perf_counter() - t

    t = time.perf_counter()
    models = {
        "map_prior": _fit(_calibrated(config.seed, config.n_actions, "distance_only"), stacked),
        "people_as_sensors": _fit(_calibrated(config.seed, config.n_actions, "all"), stacked),
    }
    candidates: list[dict[str, Any]] = []
    for family, k in config.best_candidates:
        spec = ModelSpec(family, mapping.window.window_s, k, config.seed)
        if family == "kmeans" and k == config.n_actions:
            model = models["people_as_sensors"]
        else:
            model = _fit(estimator_config(spec), stacked)
        candidates.append(
            {
                "family": family,
                "k": k,
                "name": spec.name,
                "validation_frame_ap": _frame_ap(model, validation_frames, mapping),
                "model": model,
            }
        )
    chosen = max(candidates, key=lambda c: (round(c["validation_frame_ap"], 12), -c["k"]))
    models["best"] = chosen["model"]
    best_is_pas = chosen["model"] is models["people_as_sensors"]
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

    table = build_table(config, rows, split, candidates, chosen, best_is_pas)
    write_json(out / "driving.json", table)
    from pasmap.experiments.driving import plots, report

    (out / "driving.md").write_text(report.driving_markdown(table), encoding="utf-8")
    plots.write_safety_efficiency(out / "fig_safety_efficiency.png", table)
    _save_models(out, models, table, config)
    write_json(out / "config.json", {"experiment": "driving", **asdict(config)})
    timings["total_s"] = time.perf_counter() - started
    write_json(out / "timings.json", {k: round(v, 3) for k, v in timings.items()})
    return table


def build_table(
    config: DrivingConfig,
    rows: list[dict[str, Any]],
    split: dict[str, list[int]],
    candidates: list[dict[str, Any]],
    chosen: dict[str, Any],
    best_is_pas: bool,
) -> dict[str, Any]:
    """The results as plain data (``driving.json``): choices on validation, scores on test."""
    val, test = split["validation"], split["test"]
    phantom_val = _rows_of(rows, "phantom", PHANTOM_TAU, val)
    reference_nm = _rate(phantom_val, "near_miss")
    taus: dict[str, float | None] = {"oracle": None, "ignore_occlusions": None, "phantom": PHANTOM_TAU}
    selection: dict[str, Any] = {}
    for policy in MAP_POLICIES:
        chosen_tau, how, grid = choose_tau(rows, policy, config.taus, val, reference_nm)
        taus[policy] = chosen_tau
        selection[policy] = {"tau": chosen_tau, "rule": how, "validation_grid": grid}
    ref_test = _rows_of(rows, REFERENCE, None, test)
    policies: dict[str, Any] = {}
    test_rows: dict[str, list[dict[str, Any]]] = {}
    for policy, policy_tau in taus.items():
        mine = _rows_of(rows, policy, policy_tau, test)
        test_rows[policy] = mine
        policies[policy] = {"tau": policy_tau, **summarise(mine, ref_test, config.n_bootstrap, config.seed)}
    paired = {}
    for a, b in PAIRED:
        lost_a = [r["time_to_pass_s"] for r in test_rows[a]]
        lost_b = [r["time_to_pass_s"] for r in test_rows[b]]
        mean, lo, hi = paired_difference(lost_a, lost_b, config.n_bootstrap, config.seed)
        nm = sum(r["near_miss"] for r in test_rows[a]) - sum(r["near_miss"] for r in test_rows[b])
        paired[f"{a}-{b}"] = {"time_lost_s_mean": mean, "ci95": [lo, hi], "near_miss_count_difference": nm}
    curves: dict[str, list[dict[str, Any]]] = {}
    for policy in ("oracle", "ignore_occlusions", "phantom", *MAP_POLICIES):
        grid_taus: list[float | None] = list(config.taus) if policy in MAP_POLICIES else [taus[policy]]
        curves[policy] = []
        for grid_tau in grid_taus:
            mine = _rows_of(rows, policy, grid_tau, test)
            s = summarise(mine, ref_test, config.n_bootstrap, config.seed)
            curves[policy].append(
                {
                    "tau": grid_tau,
                    "near_miss_rate": s["near_miss_rate"],
                    "collision_rate": s["collision_rate"],
                    "time_lost_s_mean": s["time_lost_s_mean"],
                    "chosen": grid_tau == taus[policy],
                }
            )
    with_ped = [i for i, r in zip(test, ref_test, strict=True) if r["behaviour"] != "none"]
    sanity = {
        p: sum(r["collision"] for r in _rows_of(rows, p, taus[p], test))
        for p in ("oracle", "ignore_occlusions", "phantom")
    }
    sanity_val = {
        p: sum(r["collision"] for r in _rows_of(rows, p, taus[p], val))
        for p in ("oracle", "ignore_occlusions", "phantom")
    }
    keep = (
        "trial",
        "behaviour",
        "collision",
        "near_miss",
        "hard_brake",
        "timed_out",
        "min_distance_m",
        "min_ttc_s",
        "time_to_pass_s",
        "peak_jerk_mps3",
    )
    return {
        "seed": config.seed,
        "n_trials": config.n_trials,
        "n_train_trials": len(split["train"]),
        "n_validation_trials": len(val),
        "n_test_trials": len(test),
        "n_test_trials_with_pedestrian": len(with_ped),
        "split": split,
        "reference": REFERENCE,
        "phantom_validation_near_miss_rate": reference_nm,
        "best_model": {
            "chosen": chosen["name"],
            "same_as_people_as_sensors": best_is_pas,
            "criterion": "validation frame AP (open loop, pedestrian layer)",
            "candidates": [{k: c[k] for k in ("family", "k", "name", "validation_frame_ap")} for c in candidates],
        },
        "tau_selection": selection,
        "policies": policies,
        "paired_time_lost": paired,
        "curves_test": curves,
        "collisions_test": sanity,
        "collisions_validation": sanity_val,
        "trials_test": {p: [{k: r[k] for k in keep} for r in test_rows[p]] for p in test_rows},
        "planner": asdict(config.planner),
    }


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
