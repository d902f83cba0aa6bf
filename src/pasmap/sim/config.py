"""Configuration of the built-in crosswalk simulator: scene geometry, drivers, pedestrians, study.

Every field carries its unit in its name and is checked in ``__post_init__``. The ranges and their
published sources are documented in ``docs/simulator.md`` (figures from
``docs/human_factors.md``); the paper's own setup is Section III-A of Afolabi et al. (2018).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pasmap.sim.scene import (
    SceneConfig,
    SceneVariation,
    _check_positive,
    _check_range,
    _is_int,
)

__all__ = [
    "PEDESTRIAN_BEHAVIOURS",
    "PedestrianParams",
    "SceneConfig",
    "SceneVariation",
    "StudyConfig",
    "SubjectParams",
    "TrafficConfig",
    "default_subjects",
]

#: Pedestrian behaviours of Section III-A ("none": no pedestrian in the trial).
PEDESTRIAN_BEHAVIOURS: tuple[str, ...] = ("none", "cross", "wait", "stand")


@dataclass(frozen=True)
class PedestrianParams:
    """Pedestrian model: speeds, gap acceptance and where they appear and cross.

    Walking speed ~ N(mean, sd) truncated to ``walk_speed_range_mps`` (adult mean 1.2-1.4 m/s, MUTCD
    1.07 m/s, older 0.9-1.0 m/s); a ``hurried_fraction`` of bold crossers jog at
    ``hurried_speed_range_mps`` (2-3 m/s). A waiting pedestrian accepts a gap of
    ``wait_gap_range_s`` (4-7 s) or goes once the car visibly slows or stops.
    """

    radius_m: float = 0.3
    walk_speed_mean_mps: float = 1.35
    walk_speed_sd_mps: float = 0.25
    walk_speed_range_mps: tuple[float, float] = (0.9, 2.5)
    hurried_fraction: float = 0.3
    hurried_speed_range_mps: tuple[float, float] = (1.8, 2.5)
    accel_mps2: float = 1.2
    #: Start candidates: behind the shelter (centre about this far behind its back face) from this
    #: far before its far end, or beside its far end on the sidewalk [m].
    start_behind_shelter_m: float = 0.4
    start_x_before_shelter_end_m: float = 2.0
    #: Where the pedestrian crosses: x offset from the crosswalk's near edge [m].
    crossing_x_offset_m: tuple[float, float] = (0.6, 2.4)
    #: Gap (time for the car to reach the crossing line) a bold crosser still accepts [s].
    bold_gap_range_s: tuple[float, float] = (2.0, 3.0)
    wait_gap_range_s: tuple[float, float] = (4.0, 7.0)
    #: The car "visibly slows" when its speed falls below this fraction of its speed on arrival.
    slowed_speed_ratio: float = 0.7
    start_delay_range_s: tuple[float, float] = (0.3, 1.0)

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "radius_m",
            "walk_speed_mean_mps",
            "walk_speed_sd_mps",
            "accel_mps2",
            "start_behind_shelter_m",
            "start_x_before_shelter_end_m",
        )
        _check_range("walk_speed_range_mps", self.walk_speed_range_mps, 0.1, 4.0)
        _check_range("hurried_speed_range_mps", self.hurried_speed_range_mps, 0.1, 4.0)
        _check_range("crossing_x_offset_m", self.crossing_x_offset_m, 0.0, 100.0)
        _check_range("bold_gap_range_s", self.bold_gap_range_s, 0.0, 30.0)
        _check_range("wait_gap_range_s", self.wait_gap_range_s, 0.0, 30.0)
        _check_range("start_delay_range_s", self.start_delay_range_s, 0.0, 10.0)
        if not 0.0 <= self.hurried_fraction <= 1.0:
            raise ValueError(f"PedestrianParams.hurried_fraction must be in [0, 1], got {self.hurried_fraction}")
        if not 0.0 < self.slowed_speed_ratio < 1.0:
            raise ValueError(f"PedestrianParams.slowed_speed_ratio must be in (0, 1), got {self.slowed_speed_ratio}")


@dataclass(frozen=True)
class SubjectParams:
    """One simulated subject: a stochastic driver model (IDM base + yielding decision).

    Longitudinal control is the Intelligent Driver Model (Treiber, Hennecke, Helbing 2000) with the
    subject's ``max_accel_mps2``, ``comfort_decel_mps2``, ``time_headway_s`` and ``min_gap_m``;
    a yield is a virtual stopped obstacle at the crosswalk's near edge. Per-trial variability:
    initial speed ``preferred_speed_mps`` + N(0, ``trial_speed_sd_mps``), an Ornstein-Uhlenbeck
    desired-speed noise (``speed_noise_sd_mps``, ``speed_noise_time_s``), a lognormal reaction time
    (median ``reaction_time_s``, log-sd ``reaction_time_log_sd``, clipped to ``reaction_time_range_s``)
    that delays the first sighting (``tracking_delay_ratio`` times it afterwards)
    and the discretionary choice when a pedestrian is seen (``yield_probability``; otherwise
    ``speed_up_probability``, then ``slow_probability``, else ignore).
    """

    subject_id: int
    name: str
    preferred_speed_mps: float
    reaction_time_s: float
    max_accel_mps2: float
    comfort_decel_mps2: float
    firm_decel_mps2: float
    yield_probability: float
    speed_up_probability: float
    slow_probability: float
    time_headway_s: float = 1.2
    min_gap_m: float = 1.5
    emergency_decel_mps2: float = 7.5
    trial_speed_sd_mps: float = 0.3
    speed_noise_sd_mps: float = 0.2
    speed_noise_time_s: float = 3.0
    reaction_time_log_sd: float = 0.2
    reaction_time_range_s: tuple[float, float] = (0.5, 2.0)
    #: Once the pedestrian is in view the driver follows them with this fraction of the reaction
    #: time (an expected event: 0.7-0.75 s against 1.25 s unexpected, Green 2000).
    tracking_delay_ratio: float = 0.6
    pedal_time_s: float = 0.25
    slow_factor_range: tuple[float, float] = (0.45, 0.75)
    speed_up_boost_mps_range: tuple[float, float] = (0.8, 2.0)
    stop_patience_range_s: tuple[float, float] = (1.5, 4.0)
    #: Slowing without a pedestrian (stated assumptions, docs/simulator.md). Caution: in this share
    #: of trials the driver eases off while approaching the crosswalk and bus stop, to this factor
    #: of the desired speed, from this far before the crosswalk's near edge [m], until the front
    #: has crossed it.
    caution_probability: float = 0.35
    caution_speed_factor_range: tuple[float, float] = (0.6, 0.9)
    caution_onset_distance_range_m: tuple[float, float] = (15.0, 40.0)
    #: Distraction: in this share of trials the driver looks away once, at a time drawn from
    #: ``distraction_onset_range_s`` for ``distraction_duration_range_s``: the foot comes off the
    #: accelerator (the car coasts at ``coast_decel_mps2``) and nothing new is seen. On looking
    #: back, with ``recovery_brake_probability``, a corrective brake of ``recovery_brake_range_mps2``
    #: for ``recovery_brake_duration_range_s``.
    distraction_probability: float = 0.15
    distraction_onset_range_s: tuple[float, float] = (0.5, 6.0)
    distraction_duration_range_s: tuple[float, float] = (0.8, 2.0)
    coast_decel_mps2: float = 0.4
    recovery_brake_probability: float = 0.5
    recovery_brake_range_mps2: tuple[float, float] = (1.0, 2.5)
    recovery_brake_duration_range_s: tuple[float, float] = (0.3, 0.8)

    def __post_init__(self) -> None:
        if self.subject_id < 0:
            raise ValueError(f"SubjectParams.subject_id must be >= 0, got {self.subject_id}")
        _check_positive(
            self,
            "preferred_speed_mps",
            "reaction_time_s",
            "max_accel_mps2",
            "comfort_decel_mps2",
            "firm_decel_mps2",
            "time_headway_s",
            "min_gap_m",
            "emergency_decel_mps2",
            "speed_noise_time_s",
            "pedal_time_s",
        )
        for name in ("trial_speed_sd_mps", "speed_noise_sd_mps", "reaction_time_log_sd"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SubjectParams.{name} must be >= 0, got {getattr(self, name)}")
        for name in (
            "yield_probability",
            "speed_up_probability",
            "slow_probability",
            "caution_probability",
            "distraction_probability",
            "recovery_brake_probability",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"SubjectParams.{name} must be a probability in [0, 1], got {getattr(self, name)}")
        if not self.comfort_decel_mps2 <= self.firm_decel_mps2 <= self.emergency_decel_mps2 <= 9.0:
            raise ValueError(
                "SubjectParams: need comfort_decel_mps2 <= firm_decel_mps2 <= emergency_decel_mps2 <= 9 m/s^2, "
                f"got {self.comfort_decel_mps2}, {self.firm_decel_mps2}, {self.emergency_decel_mps2}"
            )
        if not 0.0 < self.tracking_delay_ratio <= 1.0:
            raise ValueError(f"SubjectParams.tracking_delay_ratio must be in (0, 1], got {self.tracking_delay_ratio}")
        if self.max_accel_mps2 > 2.5:
            raise ValueError(f"SubjectParams.max_accel_mps2 must be <= 2.5 m/s^2, got {self.max_accel_mps2}")
        _check_range("reaction_time_range_s", self.reaction_time_range_s, 0.0, 5.0)
        _check_range("slow_factor_range", self.slow_factor_range, 0.05, 1.0)
        _check_range("speed_up_boost_mps_range", self.speed_up_boost_mps_range, 0.0, 5.0)
        _check_range("stop_patience_range_s", self.stop_patience_range_s, 0.0, 30.0)
        _check_range("caution_speed_factor_range", self.caution_speed_factor_range, 0.3, 1.0)
        _check_range("caution_onset_distance_range_m", self.caution_onset_distance_range_m, 0.0, 200.0)
        _check_range("distraction_onset_range_s", self.distraction_onset_range_s, 0.0, 60.0)
        _check_range("distraction_duration_range_s", self.distraction_duration_range_s, 0.0, 10.0)
        _check_range("recovery_brake_range_mps2", self.recovery_brake_range_mps2, 0.0, 6.0)
        _check_range("recovery_brake_duration_range_s", self.recovery_brake_duration_range_s, 0.0, 5.0)
        if not 0.0 <= self.coast_decel_mps2 <= 2.0:
            raise ValueError(f"SubjectParams.coast_decel_mps2 must be in [0, 2] m/s^2, got {self.coast_decel_mps2}")


def default_subjects() -> tuple[SubjectParams, ...]:
    """The five simulated subjects (parameter table in ``docs/simulator.md``).

    They span the published ranges: reaction times 0.75-1.3 s (Green 2000), preferred speeds within
    the instructed 10-15 mph, re-acceleration 1-2 m/s^2, comfortable braking 1.6-3.4 m/s^2 (IDM,
    AASHTO) and yielding rates from about 25 % to 75 % (Fitzpatrick et al. 2006).
    """
    return (
        SubjectParams(
            0,
            "cautious",
            preferred_speed_mps=4.9,
            reaction_time_s=0.9,
            max_accel_mps2=1.1,
            comfort_decel_mps2=2.0,
            firm_decel_mps2=4.0,
            yield_probability=0.75,
            speed_up_probability=0.05,
            slow_probability=0.8,
            time_headway_s=1.5,
            min_gap_m=2.2,
            speed_noise_sd_mps=0.15,
            caution_probability=0.45,
        ),
        SubjectParams(
            1,
            "assertive",
            preferred_speed_mps=6.3,
            reaction_time_s=0.75,
            max_accel_mps2=2.0,
            comfort_decel_mps2=3.0,
            firm_decel_mps2=5.5,
            yield_probability=0.25,
            speed_up_probability=0.6,
            slow_probability=0.2,
            time_headway_s=1.0,
            min_gap_m=1.2,
            speed_noise_sd_mps=0.3,
            emergency_decel_mps2=8.0,
            caution_probability=0.2,
        ),
        SubjectParams(
            2,
            "average",
            preferred_speed_mps=5.6,
            reaction_time_s=1.0,
            max_accel_mps2=1.5,
            comfort_decel_mps2=2.5,
            firm_decel_mps2=4.5,
            yield_probability=0.5,
            speed_up_probability=0.25,
            slow_probability=0.5,
            time_headway_s=1.2,
            min_gap_m=1.6,
            caution_probability=0.35,
        ),
        SubjectParams(
            3,
            "late reactor",
            preferred_speed_mps=5.4,
            reaction_time_s=1.3,
            max_accel_mps2=1.4,
            comfort_decel_mps2=3.4,
            firm_decel_mps2=5.0,
            yield_probability=0.45,
            speed_up_probability=0.15,
            slow_probability=0.4,
            time_headway_s=1.3,
            min_gap_m=1.5,
            speed_noise_sd_mps=0.25,
            reaction_time_log_sd=0.25,
            caution_probability=0.3,
        ),
        SubjectParams(
            4,
            "smooth courteous",
            preferred_speed_mps=5.2,
            reaction_time_s=0.8,
            max_accel_mps2=1.0,
            comfort_decel_mps2=1.6,
            firm_decel_mps2=3.4,
            yield_probability=0.65,
            speed_up_probability=0.1,
            slow_probability=0.7,
            time_headway_s=1.4,
            min_gap_m=2.0,
            speed_noise_sd_mps=0.12,
            pedal_time_s=0.35,
            caution_probability=0.4,
        ),
    )


@dataclass(frozen=True)
class TrafficConfig:
    """Other human-driven cars in the scene (several drivers react to one pedestrian).

    Off by default: the study then has one observed driver, as in the paper. Every extra car has its
    own driver (a subject drawn at random from the study's subjects, with its own trial draws), sees
    the pedestrian past the static occluders and the other cars, follows the car ahead in its lane
    (IDM), and appears in ``Episode.others`` as a VEHICLE track with id ``car_<n>``.

    Parameters
    ----------
    n_lead_cars : int
        Cars ahead of the observed car in its lane (a queue before the crosswalk).
    n_following_cars : int
        Cars behind the observed car in its lane.
    n_left_lane_cars : int
        Cars in the left lane ahead of the ego, the first beside the observed car.
    headway_range_s : (float, float)
        Initial bumper-to-bumper time gap to the car ahead in the same lane, at the initial speed,
        on top of the follower's minimum gap [s] (IDM headways 1.0-1.5 s and more in free traffic).
    left_lane_offset_range_m : (float, float)
        Initial position of the first left-lane car's centre relative to the observed car's [m].
    """

    n_lead_cars: int = 0
    n_following_cars: int = 0
    n_left_lane_cars: int = 0
    headway_range_s: tuple[float, float] = (1.0, 2.5)
    left_lane_offset_range_m: tuple[float, float] = (2.0, 10.0)

    def __post_init__(self) -> None:
        for name in ("n_lead_cars", "n_following_cars", "n_left_lane_cars"):
            value = getattr(self, name)
            if not _is_int(value) or not 0 <= value <= 5:
                raise ValueError(f"TrafficConfig.{name} must be an integer in [0, 5], got {value!r}")
        _check_range("headway_range_s", self.headway_range_s, 0.3, 10.0)
        _check_range("left_lane_offset_range_m", self.left_lane_offset_range_m, -10.0, 30.0)

    @property
    def n_cars(self) -> int:
        """Number of extra human-driven cars."""
        return self.n_lead_cars + self.n_following_cars + self.n_left_lane_cars


@dataclass(frozen=True)
class StudyConfig:
    """The simulated user study (Section III-A): trials, subjects, time step and trial design.

    Parameters
    ----------
    n_trials : int
        Number of trials (paper: 1,440).
    n_subjects : int
        Number of subjects; trial ``i`` is driven by subject ``i % n_subjects``.
    dt_s : float
        Time step [s] (paper: 30 Hz).
    pedestrian_fraction : float
        Fraction of trials with a pedestrian (paper: half), split evenly over cross / wait / stand.
    scene : SceneConfig
        The street; with ``scene_variation`` its vehicle size, eye point, crosswalk centre and
        facade span are kept and the rest is drawn per trial.
    scene_variation : SceneVariation or None
        Ranges of the per-trial street; None drives every trial in ``scene`` itself.
    traffic : TrafficConfig
        Extra human-driven cars (default none: one observed driver).
    subjects : tuple of SubjectParams or None
        The subjects; None uses :func:`default_subjects`.
    instructed_speed_range_mps : (float, float)
        The instructed 10-15 mph; initial speeds are clipped to it.
    nominal_duration_range_s : (float, float)
        Sets the initial distance: a car holding v0 would clear the crosswalk after this long.
    appearance_time_to_crosswalk_range_s : (float, float)
        The pedestrian appears when the car is this many seconds (at v0) from the crosswalk.
    ego_gap_range_m, ego_speed_factor_range : (float, float)
        Ego start: centre-to-centre gap behind the human-driven car, and speed as a fraction of v0.
    max_duration_s, min_duration_s : float
        Cap on a trial's length, and the earliest time at which it may end.
    accel_bound_mps2 : float
        Hard bound on any car's forward acceleration.
    """

    n_trials: int = 1440
    n_subjects: int = 5
    dt_s: float = 1.0 / 30.0
    pedestrian_fraction: float = 0.5
    scene: SceneConfig = field(default_factory=SceneConfig)
    scene_variation: SceneVariation | None = field(default_factory=SceneVariation)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    pedestrian: PedestrianParams = field(default_factory=PedestrianParams)
    subjects: tuple[SubjectParams, ...] | None = None
    instructed_speed_range_mps: tuple[float, float] = (4.47, 6.71)
    nominal_duration_range_s: tuple[float, float] = (4.8, 8.4)
    appearance_time_to_crosswalk_range_s: tuple[float, float] = (2.0, 6.0)
    ego_gap_range_m: tuple[float, float] = (8.0, 12.0)
    ego_speed_factor_range: tuple[float, float] = (0.9, 1.0)
    max_duration_s: float = 10.0
    min_duration_s: float = 1.0
    accel_bound_mps2: float = 2.5

    def __post_init__(self) -> None:
        if not _is_int(self.n_trials) or self.n_trials <= 0:
            raise ValueError(f"StudyConfig.n_trials must be a positive integer, got {self.n_trials!r}")
        if not _is_int(self.n_subjects) or self.n_subjects <= 0:
            raise ValueError(f"StudyConfig.n_subjects must be a positive integer, got {self.n_subjects!r}")
        available = len(self.subjects) if self.subjects is not None else len(default_subjects())
        if self.n_subjects > available:
            raise ValueError(
                f"StudyConfig.n_subjects={self.n_subjects} but only {available} subjects are defined; "
                "pass `subjects` with at least n_subjects entries"
            )
        if not (isinstance(self.dt_s, int | float) and 0 < self.dt_s <= 0.2):
            raise ValueError(f"StudyConfig.dt_s must be in (0, 0.2] s, got {self.dt_s!r}")
        if not 0.0 <= self.pedestrian_fraction <= 1.0:
            raise ValueError(f"StudyConfig.pedestrian_fraction must be in [0, 1], got {self.pedestrian_fraction}")
        _check_range("instructed_speed_range_mps", self.instructed_speed_range_mps, 0.5, 40.0)
        _check_range("nominal_duration_range_s", self.nominal_duration_range_s, 0.5, 60.0)
        _check_range(
            "appearance_time_to_crosswalk_range_s",
            self.appearance_time_to_crosswalk_range_s,
            0.0,
            60.0,
        )
        _check_range("ego_gap_range_m", self.ego_gap_range_m, self.scene.vehicle_length_m, 100.0)
        _check_range("ego_speed_factor_range", self.ego_speed_factor_range, 0.0, 2.0)
        if not 0 < self.min_duration_s < self.max_duration_s:
            raise ValueError(
                f"StudyConfig: need 0 < min_duration_s < max_duration_s, got {self.min_duration_s}, {self.max_duration_s}"
            )
        if not 0 < self.accel_bound_mps2 <= 5.0:
            raise ValueError(f"StudyConfig.accel_bound_mps2 must be in (0, 5] m/s^2, got {self.accel_bound_mps2}")
        for s in self.resolved_subjects():
            if s.max_accel_mps2 > self.accel_bound_mps2:
                raise ValueError(f"subject {s.name}: max_accel_mps2 exceeds StudyConfig.accel_bound_mps2")

    def resolved_subjects(self) -> tuple[SubjectParams, ...]:
        """The ``n_subjects`` subjects used by the study."""
        subjects = self.subjects if self.subjects is not None else default_subjects()
        return tuple(subjects[: self.n_subjects])

    @property
    def n_max_steps(self) -> int:
        """Frames in a trial that runs to ``max_duration_s``."""
        return int(round(self.max_duration_s / self.dt_s)) + 1

    @property
    def n_min_steps(self) -> int:
        """Frames in the shortest allowed trial."""
        return int(round(self.min_duration_s / self.dt_s)) + 1
