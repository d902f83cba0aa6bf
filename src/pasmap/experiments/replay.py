"""``pasmap replay``: run the online mapper frame by frame over one trial or DUT clip and export it.

Writes ``replay.mcap`` (Foxglove), ``replay.gif`` and ``replay.json`` (frames, update rate and
the driver-evidence scores of this replay, with the warning threshold saved with the model).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import eligible_for_lead_time
from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.experiments.io import ensure_out_dir, report_written, write_json
from pasmap.experiments.online_trials import mapper_config_of, study_config
from pasmap.experiments.scoring import evidence_of_frames
from pasmap.export import Box, ReplayStep, write_replay_gif, write_replay_mcap
from pasmap.imputation import PeopleAsSensors
from pasmap.model_io import read_estimator
from pasmap.online import MapEstimate, OcclusionMapper, SensorFrame, frames_from_episode
from pasmap.online.driver_cells import driver_frame_probability, with_world_cell_states
from pasmap.pipeline import GridSpec, MappingConfig, map_episode
from pasmap.sim import simulate_study
from pasmap.trajectory import Episode

__all__ = ["replay", "run_from_args"]


def _sim_episode(
    extra: dict[str, Any],
    seed_value: int | None,
    trial: int | None,
    n_trials: int | None,
    cars: tuple[int, int] = (0, 0),
) -> Episode:
    study = extra.get("study", {})
    n = n_trials or int(study.get("n_trials", 200))
    s = seed_value if seed_value is not None else int(study.get("seed", 0))
    episodes = simulate_study(study_config(n, *cars)[0], seed=s)
    if trial is None:
        # The first test trial (never fitted on, never used for thresholds) with a pedestrian.
        same_study = s == int(study.get("seed", -1)) and n == int(study.get("n_trials", -1))
        test = (extra.get("split", {}).get("test") if same_study else None) or list(range(n))
        trial = next((i for i in test if episodes[i].labels.get("pedestrian", "none") != "none"), test[0])
    if not 0 <= trial < n:
        raise PasmapError(f"--trial {trial} is outside the study's {n} trials")
    return episodes[trial]


def _dut_episode(path: Path, clip: str, vehicle: int) -> Episode:
    from pasmap.datasets.dut import infer_dut_crosswalk, load_dut
    from pasmap.datasets.dut_interactions import interactions_from_dut

    clips = load_dut(path, scene="intersection")
    chosen = [c for c in clips if c.name == clip]
    if not chosen:
        raise PasmapError(f"{path}: no intersection clip {clip!r}; clips: {', '.join(c.name for c in clips[:12])} ...")
    crosswalk = infer_dut_crosswalk(clips).crosswalk
    episodes = interactions_from_dut(chosen, crosswalk)
    if not episodes:
        raise PasmapError(f"{path}: clip {clip} has no observed-driver interaction")
    if not 0 <= vehicle < len(episodes):
        raise PasmapError(f"clip {clip} has {len(episodes)} interaction(s); --vehicle {vehicle} is out of range")
    return episodes[vehicle]


def _steps(episode: Episode, frames: list[SensorFrame], estimates: list[MapEstimate]) -> list[ReplayStep]:
    ego = episode.ego
    assert ego is not None
    statics = tuple(Box.from_rectangle(f"static{i}", r) for i, r in enumerate(episode.static_obstacles))
    steps = []
    for k, (frame, estimate) in enumerate(zip(frames, estimates, strict=True)):
        boxes = [Box(a.track_id, a.x_m, a.y_m, a.heading_rad, a.length_m, a.width_m, "vehicle") for a in frame.agents]
        for p in episode.pedestrians:
            if p.present[k]:
                boxes.append(
                    Box(
                        p.agent_id,
                        float(p.xy_m[k, 0]),
                        float(p.xy_m[k, 1]),
                        0.0,
                        p.width_m,
                        p.width_m,
                        "pedestrian_truth",
                    )
                )
        steps.append(
            ReplayStep(
                time_s=float(frame.time_s),
                ego=Box("ego", frame.ego_x_m, frame.ego_y_m, frame.ego_heading_rad, ego.length_m, ego.width_m, "ego"),
                geometry=estimate.geometry,
                standard=estimate.standard,
                fused=estimate.probability,
                boxes=tuple(boxes) + statics,
            )
        )
    return steps


def replay(
    model_dir: Path,
    out_dir: Path,
    episode: Episode | None = None,
    seed_value: int | None = None,
    trial: int | None = None,
    n_trials: int | None = None,
    gif_frames: int = 60,
    cars: tuple[int, int] = (0, 0),
) -> dict[str, Any]:
    """Replay one episode (a simulated trial by default) and write the three files.

    ``cars`` adds (queued ahead, left lane) human-driven cars to the simulated scene.
    """
    model = PeopleAsSensors.load(model_dir)
    extra = read_estimator(model_dir, "PeopleAsSensors").extra
    out = ensure_out_dir(out_dir)
    if episode is None:
        episode = _sim_episode(extra, seed_value, trial, n_trials, cars)
    config = mapper_config_of(extra)
    mapping = (
        MappingConfig(grid=GridSpec(**extra["mapping"]["grid"]))
        if "grid" in extra.get("mapping", {})
        else MappingConfig()
    )
    frames = list(frames_from_episode(episode, mapping.lidar, tracker=mapping.tracker))
    mapper = OcclusionMapper(model, config)
    started = time.perf_counter()
    estimates = [mapper.update(frame) for frame in frames]
    elapsed = time.perf_counter() - started
    batch = map_episode(episode, mapping)
    probabilities = {
        "online": driver_frame_probability(estimates, batch),
        "standard_grid": driver_frame_probability(estimates, batch, which="standard"),
    }
    record = evidence_of_frames(with_world_cell_states(estimates, batch), {}, mapping, probabilities=probabilities)
    saved = extra.get("warning_threshold")
    thresholds = {m: float(saved[m]) if saved and m in saved else 0.5 for m in ("online", "standard_grid")}
    block = driver_evidence_block([record], ["online", "standard_grid"], "standard_grid", thresholds, n_boot=10)
    t_lidar = eligible_for_lead_time(record.pedestrian_hidden, record.pedestrian_seen)
    steps = _steps(episode, frames, estimates)
    write_replay_mcap(out / "replay.mcap", steps)
    write_replay_gif(out / "replay.gif", steps, max_frames=gif_frames, title=episode.episode_id)
    summary = {
        "episode_id": episode.episode_id,
        "labels": episode.labels,
        "frames": len(frames),
        "frames_per_second": len(frames) / elapsed if elapsed > 0 else None,
        "mapper": {
            "mode": config.mode,
            "fusion": config.fusion,
            "max_drivers": config.max_drivers,
            "world_size_m": config.world_size_m,
            "resolution_m": config.resolution_m,
        },
        "most_drivers_in_a_frame": max((len(e.drivers) for e in estimates), default=0),
        "warning_threshold_source": "saved with the model (validation trials)" if saved else "default 0.5 (none saved)",
        "lidar_first_sight_s": None if t_lidar is None else float(record.time_s[t_lidar]),
        "driver_evidence": block["methods"],
        "frame_score": {m: np.round(s, 4).tolist() for m, s in record.frame_score.items()},
        "scored_time_s": np.round(record.time_s, 4).tolist(),
    }
    write_json(out / "replay.json", summary)
    return summary


#: Options that choose or shape a simulated trial (not used with --dut), by dest.
_SIM_OPTIONS = {
    "seed": "--seed",
    "trial": "--trial",
    "trials": "--trials",
    "lead_cars": "--lead-cars",
    "left_lane_cars": "--left-lane-cars",
}


def _check(args: argparse.Namespace) -> None:
    """Everything that can be checked before any work: the model, and options that go together."""
    try:
        extra = read_estimator(args.model, "PeopleAsSensors").extra
    except PasmapError as error:
        raise PasmapError(f"--model: {error}") from None
    if args.closed_loop:
        if args.dut is not None:
            raise PasmapError("--closed-loop drives a simulated trial; it cannot go with --dut")
        for option, value in (("--lead-cars", args.lead_cars), ("--left-lane-cars", args.left_lane_cars)):
            if value is not None:
                raise PasmapError(f"{option} cannot go with --closed-loop (the driving study has no extra cars)")
        from pasmap.experiments.driving.replay import closed_loop_extra

        extra = closed_loop_extra(args.model)
    if args.dut is not None:
        if not args.clip:
            raise PasmapError("--dut needs --clip (a DUT clip name)")
        given = [option for dest, option in _SIM_OPTIONS.items() if getattr(args, dest) is not None]
        if given:
            raise PasmapError(f"{given[0]} chooses a simulated trial; it cannot go with --dut")
        return
    for option, value in (("--clip", args.clip), ("--vehicle", args.vehicle)):
        if value is not None:
            raise PasmapError(f"{option} needs --dut (it picks from a DUT clip)")
    n = args.trials or int(extra.get("study", {}).get("n_trials", 200))
    if args.trial is not None and args.trial >= n:
        raise PasmapError(f"--trial {args.trial} is outside the study's {n} trials (0 to {n - 1})")


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap replay``: checks everything it can, then replays."""
    _check(args)
    if args.closed_loop:
        from pasmap.experiments.driving.replay import replay_closed_loop

        done = replay_closed_loop(args.model, args.out, args.seed, args.trial, args.trials)
        print(f"{done['episode_id']} ({done['policy']}, tau {done['tau']:g}): {done['frames']} steps")
        report_written(args.out)
        return 0
    episode = None
    if args.dut is not None:
        episode = _dut_episode(args.dut, args.clip, args.vehicle or 0)
    summary = replay(
        args.model,
        args.out,
        episode,
        args.seed,
        args.trial,
        args.trials,
        cars=(args.lead_cars or 0, args.left_lane_cars or 0),
    )
    print(f"{summary['episode_id']}: {summary['frames']} frames at {summary['frames_per_second']:.0f} frames/s")
    report_written(args.out)
    return 0
