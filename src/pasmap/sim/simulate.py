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

import numpy as np
from tqdm import tqdm

from pasmap.sim.config import PEDESTRIAN_BEHAVIOURS, StudyConfig, SubjectParams
from pasmap.sim.driver import DriverAgent, draw_driver_plan
from pasmap.sim.pedestrian import PedestrianAgent, draw_pedestrian_plan
from pasmap.sim.world import disc_visible_scalar
from pasmap.trajectory import AgentKind, Episode, Track

__all__ = ["assign_behaviours", "simulate_study", "simulate_trial"]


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
    seq = np.random.SeedSequence(seed)
    trial_seeds = seq.spawn(config.n_trials)
    behaviours = assign_behaviours(config, np.random.default_rng(seq.spawn(1)[0]))
    subjects = config.resolved_subjects()
    episodes = []
    for i in tqdm(
        range(config.n_trials), desc="simulating trials", disable=not progress, unit="trial"
    ):
        rng = np.random.default_rng(trial_seeds[i])
        episodes.append(
            simulate_trial(config, subjects[i % config.n_subjects], behaviours[i], rng, i)
        )
    return episodes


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
        The driver; ``subject.subject_id`` names the group.
    behaviour : {"none", "cross", "wait", "stand"}
        The pedestrian's behaviour ("none": no pedestrian).
    rng : numpy.random.Generator
        The trial's own generator.
    trial_index : int
        Trial number (for ``episode_id``).

    Returns
    -------
    Episode

    Raises
    ------
    ValueError
        If ``behaviour`` is unknown.
    """
    if behaviour not in PEDESTRIAN_BEHAVIOURS:
        raise ValueError(
            f"unknown pedestrian behaviour {behaviour!r}; expected one of {PEDESTRIAN_BEHAVIOURS}"
        )
    scene, dt = config.scene, config.dt_s
    half = scene.vehicle_length_m / 2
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

    driver = DriverAgent(subject, plan, config)
    ped: PedestrianAgent | None = None
    if behaviour != "none":
        ped = PedestrianAgent(
            draw_pedestrian_plan(scene, config.pedestrian, behaviour, appear_step, rng),
            scene,
            config.pedestrian,
            dt,
        )
    r = config.pedestrian.radius_m
    box = (
        scene.bus_stop_center_x_m - scene.bus_stop_length_m / 2,
        scene.bus_stop_center_x_m + scene.bus_stop_length_m / 2,
        scene.bus_stop_center_y_m - scene.bus_stop_depth_m / 2,
        scene.bus_stop_center_y_m + scene.bus_stop_depth_m / 2,
    )
    boxes = (box,)
    delay = int(round(plan.reaction_time_s / dt))
    track_delay = int(round(subject.tracking_delay_ratio * plan.reaction_time_s / dt))
    n_max, n_min = config.n_max_steps, config.n_min_steps

    xs: list[float] = []
    vs: list[float] = []
    p_x: list[float] = []
    p_y: list[float] = []
    p_v: list[float] = []
    p_h: list[float] = []
    p_present: list[bool] = []
    p_visible: list[bool] = []
    v = v0
    a = 0.0
    last_seen = -1
    ey = lane_y + eye_dy
    for k in range(n_max):
        if ped is not None:
            if k == appear_step:
                ped.appear(_hidden_start(ped, x + eye_dx, ey, v, boxes, r))
            p_x.append(ped.x)
            p_y.append(ped.y)
            p_v.append(ped.speed)
            p_h.append(ped.heading)
            p_present.append(ped.present)
            p_visible.append(
                ped.present and disc_visible_scalar(x + eye_dx, ey, ped.x, ped.y, r, boxes)
            )
        xs.append(x)
        vs.append(v)
        rear = x - half
        if k == n_max - 1 or (
            k >= n_min - 1 and (rear > far_x or ego_x0 + ego_v * (k * dt) + half >= rear)
        ):
            break
        perceived = None
        if ped is not None:
            # First sighting after the full reaction time; then tracked with the shorter delay.
            j = k - (delay if last_seen < 0 else track_delay)
            if j > last_seen and p_visible[j]:
                last_seen = j
            if last_seen >= 0:
                perceived = (p_x[last_seen], p_y[last_seen], p_v[last_seen])
        a = driver.acceleration(k, x, v, a, perceived)
        if ped is not None:
            ped.advance(x + half, rear, v, a)
        x = x + v * dt + 0.5 * a * dt * dt
        v = max(0.0, v + a * dt)

    n = len(xs)
    time_s = np.asarray(np.arange(n) * dt, dtype=np.float64)
    length, width = scene.vehicle_length_m, scene.vehicle_width_m
    observed = Track(
        "driver",
        AgentKind.VEHICLE,
        np.column_stack([np.asarray(xs), np.full(n, lane_y)]),
        np.zeros(n),
        np.asarray(vs),
        np.ones(n, dtype=bool),
        length,
        width,
    )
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
    return Episode(
        episode_id=f"trial_{trial_index:04d}",
        time_s=time_s,
        observed=observed,
        ego=ego,
        others=others,
        static_obstacles=(scene.bus_stop(), *scene.buildings()),
        crosswalk=scene.crosswalk(),
        group=f"subject_{k_subj}",
        labels={
            "pedestrian": behaviour,
            "subject": str(k_subj),
            "driver_response": driver.response,
        },
    )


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
