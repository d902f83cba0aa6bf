"""Closed-loop trials: the ego drives, on whatever its policy makes of its own sensors.

The open-loop study (:func:`pasmap.sim.simulate_trial`) moves the ego at a constant speed. Here
the ego's acceleration comes from an :class:`EgoPolicy` at every step, the pedestrian watches the
ego as it watches the other cars (gap acceptance, yielding), and the trial runs until the ego's
rear has passed the crosswalk's far edge, or a timeout.

The policy sees :class:`EgoSensors` only: the ego's own pose and speed, a lidar sweep cast from
the ego against the street, the cars and the pedestrian, the pedestrian when that sweep sees it,
and what the ego's tracker reports of every other car (noisy positions through a causal constant-acceleration Kalman filter, the same
filter and noise streams as :func:`pasmap.tracking.estimate_track` gives the open-loop frames).
It is also handed the step's :class:`GroundTruth`; a policy that is not the oracle must not read
it (the driving study's tests poison it to check). This module defines the protocol and knows
nothing of mappers or planners: the study wires them in.

A trial draws exactly what the open-loop trial with the same generator draws, in the same order
(street, observed driver, ego gap and speed, extra cars, pedestrian), so closed-loop trial ``i``
of a seed meets the street, drivers and pedestrian of open-loop trial ``i``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.raycast import first_hit_distances, segments_from_rectangles, sweep_segment_distances
from pasmap.sim.closed_loop_tracker import OnlineTrack
from pasmap.sim.closed_loop_types import (
    ClosedLoopConfig,
    ClosedLoopTrial,
    DetectedPedestrian,
    EgoPolicy,
    EgoSensors,
    GroundTruth,
    TrackedVehicle,
)
from pasmap.sim.config import PEDESTRIAN_BEHAVIOURS, StudyConfig, SubjectParams
from pasmap.sim.driver import DriverAgent, draw_driver_plan
from pasmap.sim.pedestrian import PedestrianAgent, draw_pedestrian_plan
from pasmap.sim.scene import SceneConfig, draw_scene
from pasmap.sim.simulate import _Car, _extra_cars, _hidden_start, assign_behaviours
from pasmap.sim.world import disc_visible_scalar
from pasmap.tracking import track_rng

__all__ = [
    "ClosedLoopConfig",
    "DetectedPedestrian",
    "ClosedLoopTrial",
    "EgoPolicy",
    "EgoSensors",
    "GroundTruth",
    "TrackedVehicle",
    "TrialSetup",
    "simulate_closed_loop",
    "trial_setups",
]


@dataclass(frozen=True)
class TrialSetup:
    """Who drives trial ``index`` of a study, what the pedestrian does, and its seed."""

    index: int
    subject: SubjectParams
    behaviour: str
    seed_sequence: np.random.SeedSequence


def trial_setups(config: StudyConfig, seed: int) -> list[TrialSetup]:
    """The subject, behaviour and generator seed of every trial, exactly as :func:`simulate_study` uses them."""
    seq = np.random.SeedSequence(seed)
    trial_seeds = seq.spawn(config.n_trials)
    behaviours = assign_behaviours(config, np.random.default_rng(seq.spawn(1)[0]))
    subjects = config.resolved_subjects()
    return [
        TrialSetup(i, subjects[i % config.n_subjects], behaviours[i], trial_seeds[i]) for i in range(config.n_trials)
    ]


_NO_SEGMENTS = np.zeros((0, 2, 2))
#: Beams either side of a disc's angular extent that are cast at it too (against rounding).
_DISC_BEAM_MARGIN = 3


def _disc_beam_distances(
    origin: NDArray[np.float64],
    cos_a: NDArray[np.float64],
    sin_a: NDArray[np.float64],
    discs: NDArray[np.float64],
    px: float,
    py: float,
    radius_m: float,
) -> tuple[slice | NDArray[np.intp] | None, NDArray[np.float64]]:
    """:func:`first_hit_distances` of the sweep against one disc, cast only along the beams that can meet it.

    Returns the beams cast (a slice or an index; None: all of them) and their distances; every
    other beam misses the disc (inf). A beam farther in bearing from the disc's centre than
    ``asin(r / distance)`` misses it; the others, with a margin, get the same per-beam formula.
    An origin within twice the radius casts every beam.
    """
    n_beams = cos_a.size
    dx, dy = px - float(origin[0]), py - float(origin[1])
    distance = math.hypot(dx, dy)
    if distance <= 2.0 * radius_m:
        return None, first_hit_distances(origin, cos_a, sin_a, _NO_SEGMENTS, discs)
    step = 2.0 * math.pi / n_beams
    centre = (math.atan2(dy, dx) + math.pi) / step
    half = math.asin(radius_m / distance) / step
    first = math.floor(centre - half) - _DISC_BEAM_MARGIN
    last = math.ceil(centre + half) + _DISC_BEAM_MARGIN
    if last - first + 1 >= n_beams:
        return None, first_hit_distances(origin, cos_a, sin_a, _NO_SEGMENTS, discs)
    beams: slice | NDArray[np.intp]
    if 0 <= first and last < n_beams:  # no wrap-around: the same beams as a view
        beams = slice(first, last + 1)
    else:
        beams = np.arange(first, last + 1) % n_beams
    # first_hit_distances' disc formula for this one disc, its centre more than 2 r away (so
    # c2 > 0 and the inside case never applies): proj -/+ sqrt(proj^2 - c2) per beam.
    cx, cy, r = float(discs[0, 0]) - float(origin[0]), float(discs[0, 1]) - float(origin[1]), float(discs[0, 2])
    proj = cos_a[beams] * cx + sin_a[beams] * cy
    disc = proj * proj - (cx * cx + cy * cy - r * r)
    # A negative discriminant is a miss whatever its root: the root of 0 there spares the warning.
    t_near = proj - np.sqrt(np.maximum(disc, 0.0))
    return beams, np.where((disc >= 0) & (t_near >= 0), t_near, np.inf)


def simulate_closed_loop(
    config: StudyConfig,
    setup: TrialSetup,
    policy: EgoPolicy,
    loop: ClosedLoopConfig | None = None,
) -> ClosedLoopTrial:
    """Run one closed-loop trial with ``policy`` driving the ego.

    Parameters
    ----------
    config : StudyConfig
        The study (street variation, drivers, pedestrians, traffic, time step).
    setup : TrialSetup
        From :func:`trial_setups`: the same trial as the open-loop study's.
    policy : EgoPolicy
    loop : ClosedLoopConfig, optional

    Returns
    -------
    ClosedLoopTrial
    """
    loop = loop or ClosedLoopConfig()
    behaviour = setup.behaviour
    if behaviour not in PEDESTRIAN_BEHAVIOURS:
        raise ValueError(f"unknown pedestrian behaviour {behaviour!r}; expected one of {PEDESTRIAN_BEHAVIOURS}")
    rng = np.random.default_rng(setup.seed_sequence)
    subject = setup.subject
    dt = config.dt_s
    scene: SceneConfig
    if config.scene_variation is None:
        scene, lane_offset = config.scene, 0.0
    else:
        scene, lane_offset = draw_scene(config.scene, config.scene_variation, rng)
    half = scene.vehicle_length_m / 2
    half_w = scene.vehicle_width_m / 2
    lane_y = scene.right_lane_center_y_m
    eye_dx, eye_dy = scene.driver_eye_offset_m
    far_x = scene.crosswalk_far_x_m

    # The same draws, in the same order, as simulate_trial.
    plan = draw_driver_plan(config, subject, rng)
    v0 = plan.initial_speed_mps
    nominal_s = float(rng.uniform(*config.nominal_duration_range_s))
    d0 = max(nominal_s * v0 - (scene.crosswalk_width_m + scene.vehicle_length_m), 5.0)
    x = scene.crosswalk_near_x_m - d0 - half
    ego_gap = float(rng.uniform(*config.ego_gap_range_m))
    ego_speed0 = v0 * float(rng.uniform(*config.ego_speed_factor_range))
    tta0 = d0 / v0
    lead = min(float(rng.uniform(*config.appearance_time_to_crosswalk_range_s)), tta0)
    appear_step = int(round((tta0 - lead) / dt))
    observed = _Car(
        "driver",
        DriverAgent(subject, plan, config, scene),
        x,
        v0,
        lane_y + lane_offset,
        eye_dy,
        plan.reaction_time_s,
        subject.tracking_delay_ratio,
        dt,
        False,
    )
    cars = [observed, *_extra_cars(config, scene, observed, rng)]
    ped: PedestrianAgent | None = None
    if behaviour != "none":
        ped = PedestrianAgent(
            draw_pedestrian_plan(scene, config.pedestrian, behaviour, appear_step, rng), scene, config.pedestrian, dt
        )
    extra = cars[1:]
    r = config.pedestrian.radius_m
    boxes = tuple(
        (
            o.center_x_m - o.length_m / 2,
            o.center_x_m + o.length_m / 2,
            o.center_y_m - o.width_m / 2,
            o.center_y_m + o.width_m / 2,
        )
        for o in scene.occluders()
    )
    episode_id = f"trial_{setup.index:04d}"
    static_corners = np.array([o.corners_xy_m() for o in scene.static_obstacles()]).reshape(-1, 4, 2)
    static_seg = segments_from_rectangles(static_corners)
    angles = loop.lidar.angles_rad()
    cos_a, sin_a = np.cos(angles), np.sin(angles)
    max_range = loop.lidar.max_range_m
    n_beams = loop.lidar.n_beams
    trackers = {
        car.track_id: OnlineTrack(loop.tracker, episode_id if car is observed else f"{episode_id}/{car.track_id}")
        for car in cars
    }
    crosswalk = scene.crosswalk()
    ped_rng = track_rng(loop.tracker, f"{episode_id}/pedestrian")

    ego_x, ego_v, ego_y = x - ego_gap, ego_speed0, scene.left_lane_center_y_m
    ego_a = 0.0
    n_max = config.n_max_steps
    policy.reset()
    # Commands in flight: the one applied now was given actuation_delay_s ago (none before: coast).
    pending: deque[float] = deque([0.0] * int(round(loop.actuation_delay_s / dt)))
    xs: list[float] = []
    vs: list[float] = []
    accels: list[float] = []
    p_x: list[float] = []
    p_y: list[float] = []
    p_v: list[float] = []
    p_present: list[bool] = []
    car_xs: dict[str, list[float]] = {c.track_id: [] for c in cars}
    passed = math.nan
    unit_box = np.array([[half, half_w], [-half, half_w], [-half, -half_w], [half, -half_w]])
    # The street's edges, then every car's box edges (the car's centre plus its unit box's edges:
    # the same sums as the edges of its corners), refilled in place each step.
    unit_seg = segments_from_rectangles(unit_box[None])
    n_static = static_seg.shape[0]
    seg = np.empty((n_static + unit_seg.shape[0] * len(cars), 2, 2))
    seg[:n_static] = static_seg
    car_seg = seg[n_static:].reshape(len(cars), unit_seg.shape[0], 2, 2)
    car_xy = np.empty((len(cars), 1, 1, 2))  # each car's centre, refilled each step
    car_xy_flat = car_xy.reshape(-1)
    for k in range(n_max):
        t = k * dt
        # Every car's footprint at the start of the step (the cars move only at its end).
        car_boxes = tuple((c.x - half, c.x + half, c.y - half_w, c.y + half_w) for c in cars)
        if ped is not None:
            if k == appear_step:
                ped.appear(_hidden_start(ped, observed.x + eye_dx, observed.eye_y, observed.v, boxes, r))
            p_x.append(ped.x)
            p_y.append(ped.y)
            p_v.append(ped.speed)
            p_present.append(ped.present)
            for i, car in enumerate(cars):
                if not ped.present:
                    car.visible.append(False)
                    continue
                view = boxes
                if extra:
                    view = boxes + car_boxes[:i] + car_boxes[i + 1 :]
                car.visible.append(disc_visible_scalar(car.x + eye_dx, car.eye_y, ped.x, ped.y, r, view))
        for car in cars:
            car.xs.append(car.x)
            car.vs.append(car.v)
            car_xs[car.track_id].append(car.x)
        xs.append(ego_x)
        vs.append(ego_v)
        if ego_x - half > far_x:
            passed = t
            accels.append(0.0)
            break
        if k == n_max - 1:
            accels.append(0.0)
            break

        # The ego's sensors: a lidar sweep from its centre, its tracker's cars.
        car_xy_flat[:] = [v for c in cars for v in (c.x, c.y)]
        np.add(unit_seg, car_xy, out=car_seg)
        ped_on = ped is not None and ped.present
        origin = np.array([ego_x, ego_y])
        ranges = sweep_segment_distances(origin, n_beams, seg)
        pedestrians: tuple[DetectedPedestrian, ...] = ()
        if ped_on and ped is not None:
            # Only the beams cast at the pedestrian can change (the others meet it at inf).
            discs = np.array([[ped.x, ped.y, r]])
            beams, to_ped = _disc_beam_distances(origin, cos_a, sin_a, discs, ped.x, ped.y, r)
            if beams is None:
                beams = slice(None)
            swept = ranges[beams]
            on_ped = to_ped < swept
            ranges[beams] = np.minimum(swept, to_ped)
            if (on_ped & (to_ped <= max_range)).any():
                noise = ped_rng.normal(0.0, 1.0, size=2) * loop.tracker.position_noise_m
                pedestrians = (DetectedPedestrian("pedestrian", ped.x + float(noise[0]), ped.y + float(noise[1]), r),)
        ranges[ranges > max_range] = np.inf
        tracked = []
        for car in cars:
            est = trackers[car.track_id].measure(t, car.x, car.y)
            if est is not None:
                tracked.append(
                    TrackedVehicle(
                        car.track_id,
                        est[0],
                        est[1],
                        0.0,
                        scene.vehicle_length_m,
                        scene.vehicle_width_m,
                        est[2],
                        est[3],
                        est[4],
                    )
                )
        sensors = EgoSensors(t, ego_x, ego_y, 0.0, ego_v, ego_speed0, ranges, tuple(tracked), pedestrians, crosswalk)
        truth = GroundTruth((ped.x, ped.y) if ped_on and ped is not None else None, r, car_boxes)
        command = float(policy.acceleration(sensors, truth))
        if not math.isfinite(command):
            raise ValueError(f"{episode_id}: the ego policy returned a non-finite acceleration {command!r}")
        pending.append(min(max(command, -loop.max_brake_mps2), loop.max_accel_mps2))
        ego_a = pending.popleft()
        if ego_v <= 0.0 and ego_a < 0.0:
            ego_a = 0.0
        accels.append(ego_a)

        for car in cars:
            perceived = None
            if ped is not None:
                j = k - (car.delay if car.last_seen < 0 else car.track_delay)
                drv = car.driver
                if j > car.last_seen and car.visible[j] and not drv.distract_on <= j < drv.distract_off:
                    car.last_seen = j
                if car.last_seen >= 0:
                    perceived = (p_x[car.last_seen], p_y[car.last_seen], p_v[car.last_seen])
            leader = None if car.leader is None else (car.leader.x - half, car.leader.v)
            car.a = car.driver.acceleration(k, car.x, car.v, car.a, perceived, leader)
        if ped is not None:
            # The pedestrian judges the ego as it judges every other car, when it can see it: a
            # car standing between them hides the ego (the multiple-threat crash). Unseen, the
            # ego leaves the gap open (a car far away).
            if disc_visible_scalar(ped.x, ped.y, ego_x + half, ego_y, half_w, car_boxes):
                ego_seen = (ego_x + half, ego_x - half, ego_v, ego_a)
            else:
                ego_seen = (-1e9, -1e9 - 2 * half, max(ego_v, 1.0), 0.0)
            seen_cars = tuple((c.x + half, c.x - half, c.v, c.a) for c in extra) + (ego_seen,)
            ped.advance(observed.x + half, observed.x - half, observed.v, observed.a, seen_cars)
        for car in cars:
            car.x = car.x + car.v * dt + 0.5 * car.a * dt * dt
            car.v = max(0.0, car.v + car.a * dt)
        # A stop within the step ends there (no rolling backwards).
        if ego_a < 0 and ego_v + ego_a * dt < 0:
            ego_x += ego_v * ego_v / (-2 * ego_a)
            ego_v = 0.0
        else:
            ego_x = ego_x + ego_v * dt + 0.5 * ego_a * dt * dt
            ego_v = max(0.0, ego_v + ego_a * dt)

    n = len(xs)
    if ped is None:
        ped_xy = np.zeros((n, 2))
        present = np.zeros(n, dtype=bool)
    else:
        ped_xy = np.column_stack([p_x, p_y])
        present = np.asarray(p_present, dtype=bool)
    return ClosedLoopTrial(
        episode_id=episode_id,
        group=f"subject_{subject.subject_id}",
        behaviour=behaviour,
        time_s=np.asarray(np.arange(n) * dt, dtype=np.float64),
        ego_x_m=np.asarray(xs),
        ego_speed_mps=np.asarray(vs),
        ego_accel_mps2=np.asarray(accels),
        ego_y_m=float(ego_y),
        ego_length_m=scene.vehicle_length_m,
        ego_width_m=scene.vehicle_width_m,
        desired_speed_mps=float(ego_speed0),
        pedestrian_xy_m=ped_xy,
        pedestrian_present=present,
        pedestrian_radius_m=float(r),
        car_x_m={k_: np.asarray(v_) for k_, v_ in car_xs.items()},
        car_y_m={c.track_id: float(c.y) for c in cars},
        passed_time_s=passed,
        crosswalk_near_x_m=scene.crosswalk_near_x_m,
        crosswalk_far_x_m=far_x,
        scene_json=scene.to_json(),
    )
