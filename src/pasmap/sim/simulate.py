"""Run simulated trials of the crosswalk user study and emit :class:`~pasmap.trajectory.Episode` s.

One trial: the human-driven car approaches the crosswalk in the right lane from ``d0`` at ``v0``
(IDM driver of :mod:`pasmap.sim.driver`), the ego follows at constant velocity in the left lane,
and in half of the trials a pedestrian (:mod:`pasmap.sim.pedestrian`) appears from behind the bus
stop. The car's state obeys, exactly, ``x_{k+1} = x_k + v_k dt + a_k dt^2 / 2`` and
``v_{k+1} = max(0, v_k + a_k dt)`` with ``a_k >= -v_k / dt`` (so the ``max`` never bites beyond
rounding and the car never reverses). The ego obeys ``x(t) = x_0 + v t``.

A trial ends at the first step (after ``min_duration_s``) at which the car's rear has cleared the
crosswalk's far edge, or the ego's front bumper has reached the car's rear bumper (it would overtake
and see for itself), or ``max_duration_s`` is reached.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from tqdm import tqdm

from pasmap.sim.config import PEDESTRIAN_BEHAVIOURS, StudyConfig, SubjectParams
from pasmap.sim.driver import DriverAgent, draw_driver_plan
from pasmap.sim.pedestrian import PedestrianAgent, draw_pedestrian_plan
from pasmap.sim.scene import SCENE_LABEL, SceneConfig, draw_scene
from pasmap.sim.world import disc_visible_scalar
from pasmap.trajectory import AgentKind, Episode, Track

__all__ = ["assign_behaviours", "simulate_study", "simulate_trial", "simulate_trials"]


def assign_behaviours(config: StudyConfig, rng: np.random.Generator) -> list[str]:
    """Balanced pedestrian behaviours for the trials, in random order.

    ``round(n_trials * pedestrian_fraction)`` trials have a pedestrian, split evenly (remainders
    rotating) over "cross", "wait" and "stand"; the rest are "none". The items are dealt round-robin
    over the subjects (trial ``i`` belongs to subject ``i % n_subjects``), so each subject's counts
    differ by at most one per behaviour, then shuffled within each subject.

    Parameters
    ----------
    config : StudyConfig
    rng : numpy.random.Generator

    Returns
    -------
    list of str, length n_trials
    """
    n, n_subj = config.n_trials, config.n_subjects
    n_ped = int(round(n * config.pedestrian_fraction))
    items = ["none"] * (n - n_ped) + [PEDESTRIAN_BEHAVIOURS[1 + j % 3] for j in range(n_ped)]
    items = sorted(items, key=PEDESTRIAN_BEHAVIOURS.index)
    out = [""] * n
    for s in range(n_subj):
        slots = list(range(s, n, n_subj))
        # Deal items j = s, s + n_subj, ... to subject s; both lists have the same length.
        mine = items[s::n_subj]
        order = rng.permutation(len(slots))
        for slot, idx in zip(slots, order, strict=True):
            out[slot] = mine[idx]
    return out


def simulate_study(config: StudyConfig, seed: int, progress: bool = False) -> list[Episode]:
    """Simulate the whole study: ``config.n_trials`` independent trials.

    Parameters
    ----------
    config : StudyConfig
    seed : int
        Master seed. Trial ``i`` uses ``np.random.SeedSequence(seed).spawn(n_trials)[i]``; the
        behaviour order uses the next spawned child. Same seed -> bit-identical episodes.
    progress : bool
        Show a tqdm progress bar on stderr.

    Returns
    -------
    list of Episode
        Trial ``i`` is driven by subject ``i % n_subjects``.
    """
    return simulate_trials(config, seed, range(config.n_trials), progress)


def simulate_trials(
    config: StudyConfig, seed: int, trial_indices: Sequence[int], progress: bool = False
) -> list[Episode]:
    """Trials ``trial_indices`` of ``simulate_study(config, seed)``, bit-identical to its episodes.

    Each trial has its own random stream, so any subset can be simulated apart (in another
    process, for example) and comes out as the whole study's would.

    Raises
    ------
    IndexError
        On an index outside ``[0, config.n_trials)``.
    """
    seq = np.random.SeedSequence(seed)
    trial_seeds = seq.spawn(config.n_trials)
    behaviours = assign_behaviours(config, np.random.default_rng(seq.spawn(1)[0]))
    subjects = config.resolved_subjects()
    episodes = []
    for i in tqdm(trial_indices, desc="simulating trials", disable=not progress, unit="trial"):
        if not 0 <= i < config.n_trials:
            raise IndexError(f"trial {i} outside a study of {config.n_trials} trials")
        rng = np.random.default_rng(trial_seeds[i])
        episodes.append(simulate_trial(config, subjects[i % config.n_subjects], behaviours[i], rng, i))
    return episodes


class _Car:
    """Per-step state of one human-driven car (scalar floats for the inner loop)."""

    __slots__ = (
        "track_id",
        "driver",
        "x",
        "v",
        "a",
        "y",
        "eye_y",
        "leader",
        "delay",
        "track_delay",
        "last_seen",
        "xs",
        "vs",
        "visible",
        "left_lane",
    )

    def __init__(
        self,
        track_id: str,
        driver: DriverAgent,
        x: float,
        v: float,
        y: float,
        eye_dy: float,
        reaction_time_s: float,
        tracking_delay_ratio: float,
        dt: float,
        left_lane: bool,
    ) -> None:
        self.track_id = track_id
        self.driver = driver
        self.x, self.v, self.a, self.y = x, v, 0.0, y
        self.eye_y = y + eye_dy
        self.leader: _Car | None = None
        self.delay = int(round(reaction_time_s / dt))
        self.track_delay = int(round(tracking_delay_ratio * reaction_time_s / dt))
        self.last_seen = -1
        self.xs: list[float] = []
        self.vs: list[float] = []
        self.visible: list[bool] = []
        self.left_lane = left_lane


def simulate_trial(
    config: StudyConfig,
    subject: SubjectParams,
    behaviour: str,
    rng: np.random.Generator,
    trial_index: int,
) -> Episode:
    """Simulate one trial.

    Parameters
    ----------
    config : StudyConfig
    subject : SubjectParams
        The observed driver; ``subject.subject_id`` names the group.
    behaviour : {"none", "cross", "wait", "stand"}
        The pedestrian's behaviour ("none": no pedestrian).
    rng : numpy.random.Generator
        The trial's own generator: it draws the street (``config.scene_variation``), the drivers,
        the pedestrian and any extra cars.
    trial_index : int
        Trial number (for ``episode_id``).

    Returns
    -------
    Episode
        ``others`` holds the pedestrian (if any) first, then the extra cars ``car_1``, ``car_2``,
        ... (``config.traffic``). ``labels["scene"]`` holds the street as JSON
        (:func:`pasmap.sim.scene.scene_from_episode`).

    Raises
    ------
    ValueError
        If ``behaviour`` is unknown.
    """
    if behaviour not in PEDESTRIAN_BEHAVIOURS:
        raise ValueError(f"unknown pedestrian behaviour {behaviour!r}; expected one of {PEDESTRIAN_BEHAVIOURS}")
    dt = config.dt_s
    if config.scene_variation is None:
        scene, lane_offset = config.scene, 0.0
    else:
        scene, lane_offset = draw_scene(config.scene, config.scene_variation, rng)
    half = scene.vehicle_length_m / 2
    half_w = scene.vehicle_width_m / 2
    lane_y = scene.right_lane_center_y_m
    eye_dx, eye_dy = scene.driver_eye_offset_m  # heading is 0: body and world axes coincide
    far_x = scene.crosswalk_far_x_m

    plan = draw_driver_plan(config, subject, rng)
    v0 = plan.initial_speed_mps
    nominal_s = float(rng.uniform(*config.nominal_duration_range_s))
    d0 = max(nominal_s * v0 - (scene.crosswalk_width_m + scene.vehicle_length_m), 5.0)
    x = scene.crosswalk_near_x_m - d0 - half
    ego_gap = float(rng.uniform(*config.ego_gap_range_m))
    ego_v = v0 * float(rng.uniform(*config.ego_speed_factor_range))
    ego_x0 = x - ego_gap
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
    # The extra cars draw before the pedestrian, so that a trial without one is the same until a
    # driver first sees the pedestrian.
    cars = [observed, *_extra_cars(config, scene, observed, rng)]
    ped: PedestrianAgent | None = None
    if behaviour != "none":
        ped = PedestrianAgent(
            draw_pedestrian_plan(scene, config.pedestrian, behaviour, appear_step, rng),
            scene,
            config.pedestrian,
            dt,
        )
    extra = cars[1:]
    left_cars = [c for c in extra if c.left_lane]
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
    n_max, n_min = config.n_max_steps, config.n_min_steps

    p_x: list[float] = []
    p_y: list[float] = []
    p_v: list[float] = []
    p_h: list[float] = []
    p_present: list[bool] = []
    for k in range(n_max):
        if ped is not None:
            if k == appear_step:
                ped.appear(_hidden_start(ped, observed.x + eye_dx, observed.eye_y, observed.v, boxes, r))
            p_x.append(ped.x)
            p_y.append(ped.y)
            p_v.append(ped.speed)
            p_h.append(ped.heading)
            p_present.append(ped.present)
            for car in cars:
                if not ped.present:
                    car.visible.append(False)
                    continue
                # The other cars hide the pedestrian too (all cars are axis-aligned boxes).
                view = boxes
                if extra:
                    view = boxes + tuple(
                        (c.x - half, c.x + half, c.y - half_w, c.y + half_w) for c in cars if c is not car
                    )
                car.visible.append(disc_visible_scalar(car.x + eye_dx, car.eye_y, ped.x, ped.y, r, view))
        for car in cars:
            car.xs.append(car.x)
            car.vs.append(car.v)
        rear = observed.x - half
        ego_front = ego_x0 + ego_v * (k * dt) + half
        if k == n_max - 1 or (
            k >= n_min - 1
            and (rear > far_x or ego_front >= rear or (left_cars and any(ego_front >= c.x - half for c in left_cars)))
        ):
            break
        for car in cars:
            perceived = None
            if ped is not None:
                # First sighting after the full reaction time; then tracked with the shorter delay.
                # Nothing is seen while the driver looks away.
                j = k - (car.delay if car.last_seen < 0 else car.track_delay)
                drv = car.driver
                if j > car.last_seen and car.visible[j] and not drv.distract_on <= j < drv.distract_off:
                    car.last_seen = j
                if car.last_seen >= 0:
                    perceived = (p_x[car.last_seen], p_y[car.last_seen], p_v[car.last_seen])
            leader = None if car.leader is None else (car.leader.x - half, car.leader.v)
            car.a = car.driver.acceleration(k, car.x, car.v, car.a, perceived, leader)
        if ped is not None:
            seen_cars = tuple((c.x + half, c.x - half, c.v, c.a) for c in extra)
            ped.advance(observed.x + half, rear, observed.v, observed.a, seen_cars)
        for car in cars:
            car.x = car.x + car.v * dt + 0.5 * car.a * dt * dt
            car.v = max(0.0, car.v + car.a * dt)

    n = len(observed.xs)
    time_s = np.asarray(np.arange(n) * dt, dtype=np.float64)
    length, width = scene.vehicle_length_m, scene.vehicle_width_m
    tracks = [
        Track(
            car.track_id,
            AgentKind.VEHICLE,
            np.column_stack([np.asarray(car.xs), np.full(n, car.y)]),
            np.zeros(n),
            np.asarray(car.vs),
            np.ones(n, dtype=bool),
            length,
            width,
        )
        for car in cars
    ]
    ego = Track(
        "ego",
        AgentKind.VEHICLE,
        np.column_stack([ego_x0 + ego_v * time_s, np.full(n, scene.left_lane_center_y_m)]),
        np.zeros(n),
        np.full(n, ego_v),
        np.ones(n, dtype=bool),
        length,
        width,
    )
    others: tuple[Track, ...] = ()
    if ped is not None:
        others = (
            Track(
                "pedestrian",
                AgentKind.PEDESTRIAN,
                np.column_stack([p_x, p_y]),
                np.asarray(p_h),
                np.asarray(p_v),
                np.asarray(p_present, dtype=bool),
                2 * r,
                2 * r,
            ),
        )
    k_subj = subject.subject_id
    labels = {
        "pedestrian": behaviour,
        "subject": str(k_subj),
        "driver_response": observed.driver.response,
        SCENE_LABEL: scene.to_json(),
        "driver_caution": "yes" if plan.caution_factor < 1.0 else "no",
        "driver_distraction_s": _distraction_label(plan.distraction_steps, dt),
    }
    for car in extra:
        labels[f"{car.track_id}_subject"] = str(car.driver.s.subject_id)
        labels[f"{car.track_id}_response"] = car.driver.response
        labels[f"{car.track_id}_lane"] = "left" if car.left_lane else "right"
    return Episode(
        episode_id=f"trial_{trial_index:04d}",
        time_s=time_s,
        observed=tracks[0],
        ego=ego,
        others=others + tuple(tracks[1:]),
        static_obstacles=scene.static_obstacles(),
        crosswalk=scene.crosswalk(),
        group=f"subject_{k_subj}",
        labels=labels,
    )


def _distraction_label(steps: tuple[int, int], dt: float) -> str:
    """``"<start>-<end>"`` in seconds (the driver sees nothing new in [start, end)), or "none"."""
    on, off = steps
    return "none" if off <= on else f"{on * dt!r}-{off * dt!r}"


def _extra_cars(config: StudyConfig, scene: SceneConfig, observed: _Car, rng: np.random.Generator) -> list[_Car]:
    """The extra human-driven cars of ``config.traffic``, with their leaders set (no draws when
    there are none)."""
    traffic = config.traffic
    if traffic.n_cars == 0:
        return []
    subjects = config.resolved_subjects()
    length = scene.vehicle_length_m
    eye_dy = scene.driver_eye_offset_m[1]
    cars: list[_Car] = []

    def make(x: float, y: float, left: bool) -> _Car:
        subject = subjects[int(rng.integers(len(subjects)))]
        plan = draw_driver_plan(config, subject, rng)
        lane_top = scene.left_edge_y_m if left else scene.right_lane_center_y_m + scene.lane_width_m / 2
        driver = DriverAgent(subject, plan, config, scene, lane_top_y_m=lane_top)
        car = _Car(
            f"car_{len(cars) + 1}",
            driver,
            x,
            plan.initial_speed_mps,
            y,
            eye_dy,
            plan.reaction_time_s,
            subject.tracking_delay_ratio,
            config.dt_s,
            left,
        )
        cars.append(car)
        return car

    def spacing(v: float) -> float:
        return length + 2.0 + v * float(rng.uniform(*traffic.headway_range_s))

    ahead = observed
    for _ in range(traffic.n_lead_cars):
        car = make(ahead.x + spacing(ahead.v), scene.right_lane_center_y_m, False)
        ahead.leader = car
        ahead = car
    behind = observed
    for _ in range(traffic.n_following_cars):
        car = make(behind.x - spacing(behind.v), scene.right_lane_center_y_m, False)
        car.leader = behind
        behind = car
    x = observed.x + float(rng.uniform(*traffic.left_lane_offset_range_m))
    previous: _Car | None = None
    for _ in range(traffic.n_left_lane_cars):
        car = make(x, scene.left_lane_center_y_m, True)
        if previous is not None:
            previous.leader = car
        previous = car
        x += spacing(car.v)
    return cars


def _hidden_start(
    ped: PedestrianAgent, eye_x: float, eye_y: float, v: float, boxes: tuple, r: float
) -> tuple[float, float]:
    """First start candidate hidden from the driver now and half a second later (else the first
    candidate hidden now, else the first candidate)."""
    cands = ped.plan.start_candidates_xy_m.tolist()
    later_x = eye_x + 0.5 * v
    hidden_now = None
    for cx, cy in cands:
        if not disc_visible_scalar(eye_x, eye_y, cx, cy, r, boxes):
            if not disc_visible_scalar(later_x, eye_y, cx, cy, r, boxes):
                return cx, cy
            if hidden_now is None:
                hidden_now = (cx, cy)
    return hidden_now if hidden_now is not None else (cands[0][0], cands[0][1])
