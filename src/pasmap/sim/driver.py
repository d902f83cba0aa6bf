"""Driver model of one simulated subject: IDM longitudinal control plus a yielding decision.

Longitudinal control is the Intelligent Driver Model (Treiber, Hennecke, Helbing, Phys. Rev. E 62,
2000)::

    a_cmd = a_max * (1 - (v / v_des)^4 - (s* / s)^2),   s* = s0 + max(0, v T + v^2 / (2 sqrt(a_max b)))

where the interaction term is present only while yielding (a virtual stopped obstacle at the
crosswalk's near edge, or just before the pedestrian once the car is already in the band). Without
an obstacle the free-road term is floored at ``-b`` (a driver easing off to a lower target speed does
so at a comfortable rate). The desired speed is the trial's initial speed plus Ornstein-Uhlenbeck
noise (speed keeping under an instruction to hold 10-15 mph), scaled down while "slowing" for a
pedestrian and raised while "speeding up" to pass before one.

The command is bounded to [-emergency decel, accel bound], passed through a first-order pedal lag
(time constant ``pedal_time_s``) and finally floored at ``-v/dt`` so that the exact update
``x += v dt + a dt^2 / 2``, ``v = max(0, v + a dt)`` never reverses.

The driver reacts only to what they saw ``reaction_time`` ago (perception delay): the simulator
hands in the last pedestrian state that was visible from the driver's eye at step ``k - delay``.
On the first sighting the driver makes a discretionary choice (yield if a stop at up to
``firm_decel_mps2`` is still possible, with the subject's ``yield_probability``; else speed up,
slow, or ignore); a pedestrian seen stepping into the car's path forces a yield whatever was chosen.
A yield ends when the pedestrian has cleared the lane, or after a stop of ``patience`` s when the
pedestrian just stands.

Drivers also slow without a pedestrian (so that braking is evidence, not proof): *caution* eases
the desired speed off by a drawn factor from a drawn distance before the crosswalk until the front
has crossed it; a *distraction* (a look away) lifts the foot off the accelerator so that the car
coasts, hides new sightings, and may end with a short corrective brake. With a car ahead in the same
lane (``TrafficConfig``) the IDM interaction term also follows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from pasmap.sim.config import PedestrianParams, SceneConfig, StudyConfig, SubjectParams

__all__ = ["DriverAgent", "DriverPlan", "draw_driver_plan"]

CRUISE, YIELD, SLOW, SPEED_UP = 0, 1, 2, 3


@dataclass(frozen=True)
class DriverPlan:
    """One trial's draws for the driver.

    Attributes
    ----------
    initial_speed_mps : float
        v0, the subject's preferred speed plus normal trial noise truncated to the instructed
        range [m/s].
    reaction_time_s : float
        Perception delay of this trial [s].
    speed_noise_mps : ndarray of shape (n_max_steps,)
        Ornstein-Uhlenbeck desired-speed deviation at each step [m/s].
    choice_uniforms : ndarray of shape (3,)
        Uniforms for the yield / speed-up / slow choices.
    slow_factor, speed_up_boost_mps, patience_s : float
        Desired-speed factor when slowing, boost when speeding up [m/s], patience at a stop [s].
    caution_factor : float
        Desired-speed factor while cautious (1.0: this trial's driver is not cautious).
    caution_onset_m : float
        Distance of the front bumper before the crosswalk's near edge where caution starts [m].
    distraction_steps : (int, int)
        First step of the look away and first step looking back (equal: no distraction).
    recovery_brake_mps2 : float
        Corrective deceleration on looking back (0: none) [m/s^2].
    recovery_brake_steps : int
        How many steps the corrective brake is commanded.
    """

    initial_speed_mps: float
    reaction_time_s: float
    speed_noise_mps: np.ndarray
    choice_uniforms: np.ndarray
    slow_factor: float
    speed_up_boost_mps: float
    patience_s: float
    caution_factor: float = 1.0
    caution_onset_m: float = 0.0
    distraction_steps: tuple[int, int] = (0, 0)
    recovery_brake_mps2: float = 0.0
    recovery_brake_steps: int = 0


def draw_driver_plan(config: StudyConfig, subject: SubjectParams, rng: np.random.Generator) -> DriverPlan:
    """Draw a trial's driver variability (a fixed number of draws).

    Parameters
    ----------
    config : StudyConfig
    subject : SubjectParams
    rng : numpy.random.Generator

    Returns
    -------
    DriverPlan
    """
    lo, hi = config.instructed_speed_range_mps
    # Truncated normal by rejection (a fixed 8 draws): no pile-up at the ends of the range.
    draws = subject.preferred_speed_mps + subject.trial_speed_sd_mps * rng.standard_normal(8)
    inside = draws[(draws >= lo) & (draws <= hi)]
    v0 = float(inside[0]) if inside.size else float(np.clip(draws[0], lo, hi))
    rt = subject.reaction_time_s * math.exp(subject.reaction_time_log_sd * rng.standard_normal())
    rt = float(np.clip(rt, *subject.reaction_time_range_s))
    n = config.n_max_steps
    phi = math.exp(-config.dt_s / subject.speed_noise_time_s)
    shocks = rng.standard_normal(n) * subject.speed_noise_sd_mps * math.sqrt(1.0 - phi * phi)
    shocks[0] = 0.0  # the deviation starts at 0: the car begins at exactly v0
    noise = lfilter([1.0], [1.0, -phi], shocks)  # eta_k = phi * eta_{k-1} + shock_k
    u = rng.random(9)
    dt = config.dt_s

    def between(r: tuple[float, float], q: float) -> float:
        return float(r[0] + (r[1] - r[0]) * q)

    cautious = u[0] < subject.caution_probability
    distracted = u[3] < subject.distraction_probability
    on = int(round(between(subject.distraction_onset_range_s, u[4]) / dt))
    off = on + int(round(between(subject.distraction_duration_range_s, u[5]) / dt))
    braking = distracted and u[6] < subject.recovery_brake_probability
    n_brake = int(round(between(subject.recovery_brake_duration_range_s, u[8]) / dt))
    return DriverPlan(
        initial_speed_mps=v0,
        reaction_time_s=rt,
        speed_noise_mps=noise,
        choice_uniforms=rng.random(3),
        slow_factor=float(rng.uniform(*subject.slow_factor_range)),
        speed_up_boost_mps=float(rng.uniform(*subject.speed_up_boost_mps_range)),
        patience_s=float(rng.uniform(*subject.stop_patience_range_s)),
        caution_factor=between(subject.caution_speed_factor_range, u[1]) if cautious else 1.0,
        caution_onset_m=between(subject.caution_onset_distance_range_m, u[2]),
        distraction_steps=(on, off) if distracted else (0, 0),
        recovery_brake_mps2=between(subject.recovery_brake_range_mps2, u[7]) if braking else 0.0,
        recovery_brake_steps=n_brake if braking else 0,
    )


class DriverAgent:
    """Step-wise decision and IDM acceleration of the human-driven car (scalar floats).

    Parameters
    ----------
    subject : SubjectParams
    plan : DriverPlan
    config : StudyConfig
    scene : SceneConfig or None
        The trial's street (None: ``config.scene``).
    lane_top_y_m : float or None
        y of the left edge of the car's lane (None: the right lane's); a pedestrian is in conflict
        from the right kerb up to 0.6 m past it.
    """

    __slots__ = (
        "s",
        "plan",
        "dt",
        "half_len",
        "near_x",
        "far_x",
        "cw_x",
        "band_half",
        "kerb_y",
        "lane_top_y",
        "r",
        "accel_bound",
        "noise",
        "mode",
        "seen",
        "decided",
        "yielded",
        "slowed",
        "sped_up",
        "stop_time",
        "caution_start_x",
        "distract_on",
        "distract_off",
        "brake_off",
        "coast",
    )

    def __init__(
        self,
        subject: SubjectParams,
        plan: DriverPlan,
        config: StudyConfig,
        scene: SceneConfig | None = None,
        lane_top_y_m: float | None = None,
    ) -> None:
        scene = config.scene if scene is None else scene
        ped: PedestrianParams = config.pedestrian
        self.s = subject
        self.plan = plan
        self.dt = config.dt_s
        self.half_len = scene.vehicle_length_m / 2
        self.near_x = scene.crosswalk_near_x_m
        self.far_x = scene.crosswalk_far_x_m
        self.cw_x = scene.crosswalk_center_x_m
        self.band_half = scene.crosswalk_width_m / 2
        self.kerb_y = scene.right_kerb_y_m
        self.lane_top_y = scene.right_lane_center_y_m + scene.lane_width_m / 2 if lane_top_y_m is None else lane_top_y_m
        self.r = ped.radius_m
        self.accel_bound = config.accel_bound_mps2
        self.noise = plan.speed_noise_mps.tolist()
        self.mode = CRUISE
        self.seen = False
        self.decided = False
        self.yielded = False
        self.slowed = False
        self.sped_up = False
        self.stop_time = 0.0
        self.caution_start_x = self.near_x - plan.caution_onset_m
        self.distract_on, self.distract_off = plan.distraction_steps
        self.brake_off = self.distract_off + plan.recovery_brake_steps
        self.coast = subject.coast_decel_mps2

    def distracted(self, k: int) -> bool:
        """Whether the driver is looking away at step ``k`` (sees nothing new)."""
        return self.distract_on <= k < self.distract_off

    @property
    def response(self) -> str:
        """What the driver did: "yield", "slow", "speed_up", "ignore" or "none" (never saw anyone)."""
        if self.yielded:
            return "yield"
        if self.slowed:
            return "slow"
        if self.sped_up:
            return "speed_up"
        return "ignore" if self.seen else "none"

    def _in_conflict(self, front: float, px: float, py: float) -> bool:
        return (
            self.kerb_y - 0.1 < py < self.lane_top_y + 0.6
            and abs(px - self.cw_x) < self.band_half + 1.0
            and front < px - self.r + 0.5
        )

    def _choose(self, front: float, v: float, in_conflict: bool) -> None:
        s, u = self.s, self.plan.choice_uniforms
        if in_conflict:
            self._start_yield()
            return
        room = self.near_x - front - s.min_gap_m
        can_stop = room > 0.5 and v * v / (2.0 * room) <= s.firm_decel_mps2
        if can_stop and u[0] < s.yield_probability:
            self._start_yield()
        elif u[1] < s.speed_up_probability:
            self.mode, self.sped_up = SPEED_UP, True
        elif u[2] < s.slow_probability:
            self.mode, self.slowed = SLOW, True

    def _start_yield(self) -> None:
        self.mode, self.yielded, self.stop_time = YIELD, True, 0.0

    def acceleration(
        self,
        k: int,
        x: float,
        v: float,
        a_prev: float,
        perceived: tuple[float, float, float] | None,
        leader: tuple[float, float] | None = None,
    ) -> float:
        """The acceleration applied from step ``k`` to ``k + 1`` [m/s^2].

        Parameters
        ----------
        k : int
            Step index.
        x, v, a_prev : float
            Car centre x [m], speed [m/s] and the previous step's acceleration [m/s^2].
        perceived : (x, y, speed) or None
            The pedestrian as last seen ``reaction_time`` ago, or None if never seen.
        leader : (rear x, speed) or None
            The car ahead in the same lane [m], [m/s], or None.
        """
        s = self.s
        front = x + self.half_len
        px = py = 0.0
        if perceived is not None:
            px, py, pspeed = perceived
            self.seen = True
            conflict = self._in_conflict(front, px, py)
            if not self.decided:
                self.decided = True
                if front < self.near_x - 0.5:
                    self._choose(front, v, conflict)
            if self.mode != YIELD and conflict:
                self._start_yield()
            if self.mode == YIELD:
                if py > self.lane_top_y + 0.6 or front > self.far_x:
                    self.mode = CRUISE
                elif v < 0.3:
                    self.stop_time += self.dt
                    if self.stop_time > self.plan.patience_s and not conflict and pspeed < 0.2:
                        self.mode = CRUISE
            elif self.mode in (SLOW, SPEED_UP) and front > self.far_x + 1.0:
                self.mode = CRUISE

        v_des = self.plan.initial_speed_mps + self.noise[k]
        if self.caution_start_x <= front < self.far_x:
            v_des *= self.plan.caution_factor
        a_max = s.max_accel_mps2
        if self.mode == SLOW:
            v_des *= self.plan.slow_factor
        elif self.mode == SPEED_UP:
            v_des += self.plan.speed_up_boost_mps
            a_max = min(1.5 * a_max, self.accel_bound)
        v_des = max(v_des, 0.5)
        ratio = v / v_des
        free = 1.0 - ratio * ratio * ratio * ratio
        root_ab = 2.0 * math.sqrt(a_max * s.comfort_decel_mps2)
        interaction = 0.0
        if self.mode == YIELD:
            obstacle = self.near_x if front <= self.near_x - 0.2 else px - self.r - 0.3
            gap = max(obstacle - front, 0.05)
            s_star = s.min_gap_m + max(0.0, v * s.time_headway_s + v * v / root_ab)
            interaction = (s_star / gap) ** 2
        if leader is not None:
            gap = max(leader[0] - front, 0.05)
            s_star = s.min_gap_m + max(0.0, v * s.time_headway_s + v * (v - leader[1]) / root_ab)
            interaction = max(interaction, (s_star / gap) ** 2)
        if interaction > 0.0:
            a_cmd = a_max * (free - interaction)
        else:
            a_cmd = max(a_max * free, -s.comfort_decel_mps2)
        if self.distract_on <= k < self.brake_off and self.mode != YIELD:
            # Looking away: foot off the accelerator; on looking back, a short corrective brake.
            # Only a car ahead (seen in the corner of the eye) makes the distracted driver brake more.
            if k >= self.distract_off:
                a_cmd = min(a_cmd, -self.plan.recovery_brake_mps2)
            else:
                a_cmd = min(a_cmd, -self.coast) if leader is not None else -self.coast
        a_cmd = min(max(a_cmd, -s.emergency_decel_mps2), self.accel_bound)
        a = a_prev + (a_cmd - a_prev) * min(1.0, self.dt / s.pedal_time_s)
        return max(a, -v / self.dt)
