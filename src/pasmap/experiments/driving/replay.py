"""``pasmap replay --closed-loop``: one closed-loop trial driven by a saved map policy, as MCAP + GIF.

The model folder is one that ``pasmap reproduce driving`` saved (``models/<policy>``): it holds the
policy's sensor model, its validation-chosen tau and the study (seed, trials, timeout, split).
Every step shows the ego with its speed, the fused map, the planned stop point (where the ego
would stop for the first point a pedestrian could reach) and the risk cells (hidden cells at
p >= tau that constrain the plan), with the true pedestrian and cars for reference.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from pasmap.errors import PasmapError
from pasmap.experiments.driving.metrics import trial_metrics
from pasmap.experiments.driving.policies import MapPolicy, mapper_config_for
from pasmap.experiments.io import ensure_out_dir, write_json
from pasmap.export import Box, ReplayStep, write_replay_gif, write_replay_mcap
from pasmap.imputation import PeopleAsSensors
from pasmap.model_io import read_estimator
from pasmap.pipeline import MappingConfig
from pasmap.planning import PlannerConfig
from pasmap.sim import SceneConfig, StudyConfig
from pasmap.sim.closed_loop import ClosedLoopTrial, simulate_closed_loop, trial_setups

__all__ = ["closed_loop_extra", "replay_closed_loop"]

#: Risk cells drawn per step at most (nearest the ego first).
MAX_RISK_CELLS = 400


def closed_loop_extra(model_dir: Path) -> dict[str, Any]:
    """The driving study's record saved with a model; raises naming ``--closed-loop`` if absent."""
    extra = read_estimator(model_dir, "PeopleAsSensors").extra
    if "policy" not in extra or "tau" not in extra:
        raise PasmapError(
            f"--closed-loop: {model_dir} was not saved by `pasmap reproduce driving` "
            "(use one of its models/<policy> folders)"
        )
    return extra


def _steps(trial: ClosedLoopTrial, policy: MapPolicy, tau: float) -> list[ReplayStep]:
    scene = SceneConfig.from_json(trial.scene_json)
    statics = tuple(Box.from_rectangle(f"static{i}", r) for i, r in enumerate(scene.static_obstacles()))
    margin = policy.planner.config.stop_margin_m
    steps = []
    for k, record in enumerate(policy.records):
        estimate = record.estimate
        assert estimate is not None
        x = float(trial.ego_x_m[k])
        boxes = [
            Box(car, float(xs[k]), trial.car_y_m[car], 0.0, trial.ego_length_m, trial.ego_width_m, "vehicle")
            for car, xs in trial.car_x_m.items()
        ]
        if trial.pedestrian_present[k]:
            px, py = trial.pedestrian_xy_m[k]
            d = 2 * trial.pedestrian_radius_m
            boxes.append(Box("pedestrian", float(px), float(py), 0.0, d, d, "pedestrian_truth"))
        plan = record.plan
        stop_text = "none"
        if math.isfinite(plan.conflict_distance_m):
            stop_x = x + trial.ego_length_m / 2 + max(plan.conflict_distance_m - margin, 0.0)
            boxes.append(Box("stop", stop_x, trial.ego_y_m, 0.0, 0.3, trial.ego_width_m + 0.6, "stop_point"))
            stop_text = f"{plan.conflict_distance_m - margin:.1f} m ahead"
        cells = record.sources_xy_m
        if cells.shape[0] > MAX_RISK_CELLS:
            order = ((cells[:, 0] - x) ** 2 + (cells[:, 1] - trial.ego_y_m) ** 2).argsort()[:MAX_RISK_CELLS]
            cells = cells[order]
        res = estimate.geometry.resolution_m
        boxes += [Box(f"risk{i}", float(cx), float(cy), 0.0, res, res, "risk_cell") for i, (cx, cy) in enumerate(cells)]
        limit = "none" if math.isinf(plan.safe_speed_mps) else f"{plan.safe_speed_mps:.1f} m/s"
        texts = (
            f"speed {trial.ego_speed_mps[k]:.1f} m/s (limit {limit})",
            f"accel {trial.ego_accel_mps2[k]:+.1f} m/s^2",
            f"stop point: {stop_text}",
            f"risk cells (p >= {tau:g}): {record.plan.n_sources}",
        )
        steps.append(
            ReplayStep(
                time_s=float(trial.time_s[k]),
                ego=Box("ego", x, trial.ego_y_m, 0.0, trial.ego_length_m, trial.ego_width_m, "ego"),
                geometry=estimate.geometry,
                standard=estimate.standard,
                fused=estimate.probability,
                boxes=tuple(boxes) + statics,
                texts=texts,
            )
        )
    return steps


def replay_closed_loop(
    model_dir: Path,
    out_dir: Path,
    seed_value: int | None = None,
    trial: int | None = None,
    n_trials: int | None = None,
    gif_frames: int = 60,
) -> dict[str, Any]:
    """Drive one trial with the saved policy; write ``replay.mcap``, ``replay.gif`` and ``replay.json``."""
    extra = closed_loop_extra(model_dir)
    model = PeopleAsSensors.load(model_dir)
    out = ensure_out_dir(out_dir)
    saved = extra["study"]
    n = n_trials or int(saved["n_trials"])
    seed = seed_value if seed_value is not None else int(saved["seed"])
    study = StudyConfig(n_trials=n, max_duration_s=float(saved.get("max_duration_s", 20.0)))
    setups = trial_setups(study, seed)
    if trial is None:
        same = seed == int(saved["seed"]) and n == int(saved["n_trials"])
        test = (extra.get("split", {}).get("test") if same else None) or list(range(n))
        trial = next((i for i in test if setups[i].behaviour == "cross"), test[0])
    if not 0 <= trial < n:
        raise PasmapError(f"--trial {trial} is outside the study's {n} trials")
    tau = float(extra["tau"])
    policy = MapPolicy(
        model, mapper_config_for(MappingConfig()), PlannerConfig(hidden_rule="map", risk_threshold=tau), record=True
    )
    started = time.perf_counter()
    driven = simulate_closed_loop(study, setups[trial], policy)
    elapsed = time.perf_counter() - started
    steps = _steps(driven, policy, tau)
    write_replay_mcap(out / "replay.mcap", steps)
    write_replay_gif(out / "replay.gif", steps, max_frames=gif_frames)
    summary = {
        "episode_id": driven.episode_id,
        "policy": extra["policy"],
        "tau": tau,
        "seed": seed,
        "behaviour": driven.behaviour,
        "frames": len(steps),
        "steps_per_second": driven.time_s.size / elapsed if elapsed > 0 else None,
        "metrics": trial_metrics(driven, study.max_duration_s),
    }
    write_json(out / "replay.json", summary)
    return summary
