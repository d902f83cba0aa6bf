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
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from filterpy.common import Q_discrete_white_noise
from numpy.typing import NDArray

from pasmap.lidar import Lidar
from pasmap.raycast import first_hit_distances, segments_from_rectangles, sweep_segment_distances
from pasmap.sim.config import PEDESTRIAN_BEHAVIOURS, StudyConfig, SubjectParams
from pasmap.sim.driver import DriverAgent, draw_driver_plan
from pasmap.sim.pedestrian import PedestrianAgent, draw_pedestrian_plan
from pasmap.sim.scene import SceneConfig, draw_scene
from pasmap.sim.simulate import _Car, _extra_cars, _hidden_start, assign_behaviours
from pasmap.sim.world import disc_visible_scalar
from pasmap.tracking import TrackerConfig, initial_covariance, track_rng
from pasmap.trajectory import Crosswalk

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
class TrackedVehicle:
    """One other car as the ego's tracker reports it (world frame; noise included).

    Attributes
    ----------
    track_id : str
    x_m, y_m, heading_rad : float
        Filtered position [m] and heading [rad].
    length_m, width_m : float
        Footprint [m].
    speed_mps, accel_mps2 : float
        Filtered speed [m/s] and acceleration along the direction of travel [m/s^2].
    speed_sigma_mps : float
        Standard deviation of the speed estimate [m/s] (the online mapper reads a car as a
        sensor only once it has settled).
    """

    track_id: str
    x_m: float
    y_m: float
    heading_rad: float
    length_m: float
    width_m: float
    speed_mps: float
    accel_mps2: float
    speed_sigma_mps: float = math.inf


@dataclass(frozen=True)
class DetectedPedestrian:
    """A pedestrian the ego's lidar sees: its measured centre (position noise included) and radius [m]."""

    track_id: str
    x_m: float
    y_m: float
    radius_m: float


@dataclass(frozen=True)
class EgoSensors:
    """What the ego has at one step: its own state, a lidar sweep and its tracker's cars.

    Attributes
    ----------
    time_s : float
    x_m, y_m, heading_rad : float
        Ego (and lidar) pose [m, m, rad]; the ego drives along +x.
    speed_mps : float
        Ego speed [m/s] (its own odometry).
    cruise_speed_mps : float
        The speed the ego is set to cruise at [m/s] (the open-loop ego's constant speed).
    ranges_m : ndarray of shape (n_beams,)
        Range per beam [m], beam ``k`` at ``heading - pi + k 2 pi / n_beams``; ``inf`` = no return.
    vehicles : tuple of TrackedVehicle
        The tracker's other cars (none at a car's first sighting: a track needs two measurements).
    pedestrians : tuple of DetectedPedestrian
        Pedestrians the lidar sees this step (some beam ends on them).
    crosswalk : Crosswalk
        Map context: the crossing ahead.
    """

    time_s: float
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    cruise_speed_mps: float
    ranges_m: NDArray[np.float64]
    vehicles: tuple[TrackedVehicle, ...]
    pedestrians: tuple[DetectedPedestrian, ...]
    crosswalk: Crosswalk


@dataclass(frozen=True)
class GroundTruth:
    """The true world at one step (for the oracle policy and for scoring only).

    Attributes
    ----------
    pedestrian_xy_m : (float, float) or None
        The pedestrian's centre, None when no pedestrian is present.
    pedestrian_radius_m : float
    vehicle_boxes_m : tuple of (x_min, x_max, y_min, y_max)
        The other cars' true footprints (axis-aligned: every car heads along +x).
    """

    pedestrian_xy_m: tuple[float, float] | None
    pedestrian_radius_m: float
    vehicle_boxes_m: tuple[tuple[float, float, float, float], ...]


class EgoPolicy(Protocol):
    """The ego's driver: sensors in, an acceleration out.

    ``reset`` is called once before a trial's first step; ``acceleration`` once per step, in
    time order. Only an oracle may read ``truth``.
    """

    def reset(self) -> None:
        """Forget everything from a previous trial."""

    def acceleration(self, sensors: EgoSensors, truth: GroundTruth) -> float:
        """Commanded acceleration [m/s^2] from this step to the next."""
        ...


@dataclass(frozen=True)
class ClosedLoopConfig:
    """Settings of a closed-loop trial (on top of the study's :class:`StudyConfig`).

    The timeout is the study's ``max_duration_s``: a trial whose ego has not passed the crosswalk
    by then ends there (the drivers' plans are drawn for that long).

    Attributes
    ----------
    max_accel_mps2 : float
        Bound on the ego's commanded acceleration [m/s^2].
    max_brake_mps2 : float
        Bound on the ego's braking (dry-pavement emergency braking, about 7-8 m/s^2) [m/s^2].
    actuation_delay_s : float
        The ego's system latency: a command takes effect this much later [s] (0.5 s, the upper
        end of the 0.2-0.5 s automated systems take from a perception change to braking,
        docs/human_factors.md; the planner's reaction time assumes the same).
    lidar : Lidar
        The ego's lidar.
    tracker : TrackerConfig
        How the ego's tracker perceives the other cars.
    """

    max_accel_mps2: float = 2.5
    max_brake_mps2: float = 8.0
    actuation_delay_s: float = 0.5
    lidar: Lidar = field(default_factory=Lidar)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        for name in ("max_accel_mps2", "max_brake_mps2"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"ClosedLoopConfig.{name} must be a positive number, got {value!r}")
        if not (isinstance(self.actuation_delay_s, int | float) and 0.0 <= self.actuation_delay_s <= 2.0):
            raise ValueError(f"ClosedLoopConfig.actuation_delay_s must lie in [0, 2] s, got {self.actuation_delay_s!r}")
        if self.max_brake_mps2 > 10.0:
            raise ValueError(f"ClosedLoopConfig.max_brake_mps2 must be <= 10 m/s^2, got {self.max_brake_mps2}")


@dataclass(frozen=True)
class ClosedLoopTrial:
    """One closed-loop trial, step by step (``n`` steps at the study's time step).

    Attributes
    ----------
    episode_id, group, behaviour : str
        Trial id (as the open-loop trial's), subject group, pedestrian behaviour.
    time_s : ndarray of shape (n,)
    ego_x_m, ego_speed_mps, ego_accel_mps2 : ndarray of shape (n,)
        Ego centre x [m], speed [m/s] and the acceleration applied from each step [m/s^2].
    ego_y_m, ego_length_m, ego_width_m : float
    desired_speed_mps : float
        The ego's cruising speed (the open-loop ego's constant speed).
    pedestrian_xy_m : ndarray of shape (n, 2)
        Pedestrian centre (its start point before it appears).
    pedestrian_present : ndarray of shape (n,), bool
    pedestrian_radius_m : float
    car_x_m : dict of str to ndarray of shape (n,)
        Centre x of every other car; ``car_y_m`` their (constant) y.
    car_y_m : dict of str to float
    passed_time_s : float
        When the ego's rear passed the crosswalk's far edge (NaN: not by the timeout) [s].
    crosswalk_near_x_m, crosswalk_far_x_m : float
    scene_json : str
        The trial's street (:meth:`SceneConfig.to_json`).
    """

    episode_id: str
    group: str
    behaviour: str
    time_s: NDArray[np.float64]
    ego_x_m: NDArray[np.float64]
    ego_speed_mps: NDArray[np.float64]
    ego_accel_mps2: NDArray[np.float64]
    ego_y_m: float
    ego_length_m: float
    ego_width_m: float
    desired_speed_mps: float
    pedestrian_xy_m: NDArray[np.float64]
    pedestrian_present: NDArray[np.bool_]
    pedestrian_radius_m: float
    car_x_m: dict[str, NDArray[np.float64]]
    car_y_m: dict[str, float]
    passed_time_s: float
    crosswalk_near_x_m: float
    crosswalk_far_x_m: float
    scene_json: str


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


class _OnlineTrack:
    """A causal constant-acceleration Kalman filter fed one position measurement per step.

    The equations, initialisation and noise stream of :func:`pasmap.tracking.estimate_track`
    over :func:`pasmap.tracking.measure_positions`: from the second measurement on, its
    estimates equal the batch filter's (the first report comes at the second measurement).
    The batch filter's six-state covariance stays block-diagonal (x and y never mix: F, Q, H
    and R are all per axis), so the filter runs as two three-state filters in plain floats.
    """

    __slots__ = ("config", "rng", "r2", "axes", "last_z", "last_t", "n", "_q")

    def __init__(self, config: TrackerConfig, key: str) -> None:
        self.config = config
        self.rng = track_rng(config, key)
        self.r2 = config.measurement_sigma_m**2
        self.axes: list[tuple[list[float], list[list[float]]]] = []
        self.last_z = (0.0, 0.0)
        self.last_t = 0.0
        self.n = 0
        self._q: dict[float, list[list[float]]] = {}

    def _predict_update(
        self, x: list[float], p: list[list[float]], dt: float, q: list[list[float]], z: float
    ) -> tuple[list[float], list[list[float]]]:
        h = 0.5 * dt * dt
        x0 = x[0] + dt * x[1] + h * x[2]
        x1 = x[1] + dt * x[2]
        x2 = x[2]
        # F P F^T + Q with F = [[1, dt, h], [0, 1, dt], [0, 0, 1]] (P symmetric).
        (a, b, c), (_, d, e), (_, _, f) = p
        r0 = (a + dt * b + h * c, b + dt * d + h * e, c + dt * e + h * f)
        r1 = (b + dt * c, d + dt * e, e + dt * f)
        r2 = (c, e, f)
        p00 = r0[0] + dt * r0[1] + h * r0[2] + q[0][0]
        p01 = r0[1] + dt * r0[2] + q[0][1]
        p02 = r0[2] + q[0][2]
        p11 = r1[1] + dt * r1[2] + q[1][1]
        p12 = r1[2] + q[1][2]
        p22 = r2[2] + q[2][2]
        s = p00 + self.r2
        k0, k1, k2 = p00 / s, p01 / s, p02 / s
        y = z - x0
        xs = [x0 + k0 * y, x1 + k1 * y, x2 + k2 * y]
        # Joseph form, as filterpy: (I - K H) P (I - K H)^T + K R K^T with H = [1, 0, 0], i.e.
        # P - K p0^T - p0 K^T + (P00 + R) K K^T for the first column p0.
        col = (p00, p01, p02)
        kk = (k0, k1, k2)
        full = ((p00, p01, p02), (p01, p11, p12), (p02, p12, p22))
        pn = [[full[i][j] - kk[i] * col[j] - col[i] * kk[j] + s * kk[i] * kk[j] for j in range(3)] for i in range(3)]
        return xs, pn

    def measure(self, t: float, x: float, y: float) -> tuple[float, float, float, float, float] | None:
        """Take the step's measurement; the estimate (x, y, speed, accel along travel, speed sigma) or None."""
        noise = self.rng.normal(0.0, 1.0, size=2) * self.config.position_noise_m
        z = (x + float(noise[0]), y + float(noise[1]))
        self.n += 1
        if self.n == 1:
            self.last_z, self.last_t = z, t
            return None
        if not self.axes:
            # Two-point start under the covariance it really has (tracking.initial_covariance).
            dt0 = t - self.last_t
            p0 = initial_covariance(self.config.measurement_sigma_m, dt0, self.config.initial_accel_sigma_mps2).tolist()
            self.axes = [([z[i], (z[i] - self.last_z[i]) / dt0, 0.0], [row[:] for row in p0]) for i in range(2)]
        else:
            dt = round(float(t - self.last_t), 9)
            q = self._q.get(dt)
            if q is None:
                q = self._q[dt] = Q_discrete_white_noise(dim=3, dt=dt, var=self.config.jerk_noise_mps3**2).tolist()
            self.axes = [self._predict_update(xa, pa, dt, q, z[i]) for i, (xa, pa) in enumerate(self.axes)]
        self.last_z, self.last_t = z, t
        (px, vx, ax), (py, vy, ay) = self.axes[0][0], self.axes[1][0]
        speed = math.hypot(vx, vy)
        d = max(speed, 1e-6)
        sigma = math.sqrt(max(self.axes[0][1][1][1], self.axes[1][1][1][1]))
        return px, py, speed, (ax * vx + ay * vy) / d, sigma


_NO_SEGMENTS = np.zeros((0, 2, 2))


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
        car.track_id: _OnlineTrack(loop.tracker, episode_id if car is observed else f"{episode_id}/{car.track_id}")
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
    for k in range(n_max):
        t = k * dt
        if ped is not None:
            if k == appear_step:
                ped.appear(_hidden_start(ped, observed.x + eye_dx, observed.eye_y, observed.v, boxes, r))
            p_x.append(ped.x)
            p_y.append(ped.y)
            p_v.append(ped.speed)
            p_present.append(ped.present)
            for car in cars:
                if not ped.present:
                    car.visible.append(False)
                    continue
                view = boxes
                if extra:
                    view = boxes + tuple(
                        (c.x - half, c.x + half, c.y - half_w, c.y + half_w) for c in cars if c is not car
                    )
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
        car_corners = np.array([unit_box + (c.x, c.y) for c in cars])
        seg = np.concatenate([static_seg, segments_from_rectangles(car_corners)])
        ped_on = ped is not None and ped.present
        discs = np.array([[ped.x, ped.y, r]]) if ped_on and ped is not None else np.zeros((0, 3))
        origin = np.array([ego_x, ego_y])
        ranges = sweep_segment_distances(origin, n_beams, seg)
        pedestrians: tuple[DetectedPedestrian, ...] = ()
        if ped_on and ped is not None:
            to_ped = first_hit_distances(origin, cos_a, sin_a, _NO_SEGMENTS, discs)
            on_ped = to_ped < ranges
            ranges = np.minimum(ranges, to_ped)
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
        truth = GroundTruth(
            (ped.x, ped.y) if ped_on and ped is not None else None,
            r,
            tuple((c.x - half, c.x + half, c.y - half_w, c.y + half_w) for c in cars),
        )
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
            car_boxes = tuple((c.x - half, c.x + half, c.y - half_w, c.y + half_w) for c in cars)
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
