"""Pedestrian policy: appear hidden behind the bus stop, walk to the kerb, then cross / wait / stand.

The pedestrian watches the approaching car directly (no occlusion on their side once at the kerb)
and decides with a gap-acceptance rule: the time the car's front needs to reach the crossing line.

Behaviours (Section III-A of the paper):

``cross``
    Walks on without stopping if the car is still at least ``bold_gap`` s away (2-3 s; a bold
    pedestrian still does not step right in front of a car); otherwise pauses at the kerb until
    that gap opens, the car has stopped, or it has passed.
``wait``
    Stops at the kerb and goes once the car visibly slows (speed below ``slowed_speed_ratio`` of its
    speed on arrival while braking), stops, has passed, or the gap exceeds 4-7 s; after a start
    delay of 0.3-1 s.
``stand``
    Walks to the kerb and stands there for the rest of the trial.

After crossing the pedestrian keeps walking along +y onto the far sidewalk until the trial ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pasmap.sim.config import PedestrianParams, SceneConfig

__all__ = ["PedestrianAgent", "PedestrianPlan", "draw_pedestrian_plan"]

_N_START_CANDIDATES = 40
_APPROACH, _KERB, _CROSSING = 1, 2, 3


@dataclass(frozen=True)
class PedestrianPlan:
    """One trial's pedestrian draws.

    Attributes
    ----------
    behaviour : str
        "cross", "wait" or "stand".
    appear_step : int
        Step at which the pedestrian appears (``present`` becomes True).
    start_candidates_xy_m : ndarray of shape (n, 2)
        Candidate start points behind the shelter; the first one hidden from the driver at the
        moment of appearance is used.
    kerb_xy_m : (float, float)
        Point on the kerb where the pedestrian steps off, inside the crosswalk band [m].
    walk_speed_mps, cross_speed_mps : float
        Walking speed to the kerb and across the road [m/s].
    gap_s : float
        Accepted gap (bold gap for "cross", 4-7 s for "wait") [s].
    start_delay_s : float
        Delay between deciding to cross and stepping off when waiting at the kerb [s].
    """

    behaviour: str
    appear_step: int
    start_candidates_xy_m: np.ndarray
    kerb_xy_m: tuple[float, float]
    walk_speed_mps: float
    cross_speed_mps: float
    gap_s: float
    start_delay_s: float


def draw_pedestrian_plan(
    scene: SceneConfig,
    params: PedestrianParams,
    behaviour: str,
    appear_step: int,
    rng: np.random.Generator,
) -> PedestrianPlan:
    """Draw one trial's pedestrian plan (a fixed number of draws whatever the behaviour).

    Parameters
    ----------
    scene : SceneConfig
    params : PedestrianParams
    behaviour : {"cross", "wait", "stand"}
    appear_step : int
        Step of appearance.
    rng : numpy.random.Generator

    Returns
    -------
    PedestrianPlan
    """
    lo, hi = params.walk_speed_range_mps
    # Truncated normal by rejection (a fixed 8 draws): no pile-up at the ends of the range.
    draws = rng.normal(params.walk_speed_mean_mps, params.walk_speed_sd_mps, 8)
    inside: np.ndarray = draws[(draws >= lo) & (draws <= hi)]  # reused below for a mask
    walk = float(inside[0]) if inside.size else float(np.clip(draws[0], lo, hi))
    hurried = rng.random() < params.hurried_fraction
    hurried_speed = float(rng.uniform(*params.hurried_speed_range_mps))
    if behaviour == "cross" and hurried:
        walk = max(walk, hurried_speed)
    r = params.radius_m
    back = scene.bus_stop_back_y_m
    # Candidates on the sidewalk behind the shelter and beside its far end, where the shelter's
    # shadow falls when the driver is still far away (sight lines are shallow there).
    cand = np.empty((_N_START_CANDIDATES, 2))
    cand[:, 0] = rng.uniform(
        scene.bus_stop_far_x_m - params.start_x_before_shelter_end_m,
        scene.crosswalk_near_x_m + params.crossing_x_offset_m[1],
        _N_START_CANDIDATES,
    )
    cand[:, 1] = rng.uniform(
        back - r - params.start_behind_shelter_m - 0.5,
        scene.right_kerb_y_m - 1.2,
        _N_START_CANDIDATES,
    )
    # Not inside (or touching) the shelter: push such candidates behind it.
    inside = (cand[:, 0] < scene.bus_stop_far_x_m + r + 0.05) & (cand[:, 1] > back - r - 0.05)
    # (the deeper the draw reached into the shelter, the further behind it, by at most 0.4 m).
    depth_in = np.minimum(cand[inside, 1] - back, 2.0)
    cand[inside, 1] = back - r - params.start_behind_shelter_m - 0.2 * np.maximum(depth_in, 0.0)
    # Inside the band whatever its width: at most 0.6 m short of the far edge.
    lo, hi = params.crossing_x_offset_m
    hi = max(min(hi, scene.crosswalk_width_m - 0.6), min(lo, scene.crosswalk_width_m / 2))
    kerb_x = scene.crosswalk_near_x_m + float(rng.uniform(min(lo, hi), hi))
    kerb_y = scene.right_kerb_y_m - r - 0.1
    gap_range = params.bold_gap_range_s if behaviour == "cross" else params.wait_gap_range_s
    gap = float(rng.uniform(*gap_range))
    delay = float(rng.uniform(*params.start_delay_range_s))
    return PedestrianPlan(behaviour, appear_step, cand, (kerb_x, kerb_y), walk, walk, gap, delay)


class PedestrianAgent:
    """Step-wise pedestrian state (scalar Python floats: the simulator's inner loop).

    Parameters
    ----------
    plan : PedestrianPlan
    scene : SceneConfig
    params : PedestrianParams
    dt_s : float
        Time step [s].
    """

    __slots__ = (
        "plan",
        "dt",
        "accel",
        "r",
        "x",
        "y",
        "speed",
        "heading",
        "present",
        "phase",
        "path",
        "committed",
        "car_ref_speed",
        "other_ref_speeds",
        "delay_left",
        "line_x",
        "far_x",
        "slowed_ratio",
        "_shelter_corner_x",
        "_clear_y",
    )

    def __init__(self, plan: PedestrianPlan, scene: SceneConfig, params: PedestrianParams, dt_s: float) -> None:
        self.plan = plan
        self.dt = dt_s
        self.accel = params.accel_mps2
        self.r = params.radius_m
        self.slowed_ratio = params.slowed_speed_ratio
        start = plan.start_candidates_xy_m[0]
        self.x, self.y = float(start[0]), float(start[1])
        self.speed = 0.0
        self.heading = math.pi / 2
        self.present = False
        self.phase = 0
        self.path: list[tuple[float, float]] = []
        self.committed = False
        self.car_ref_speed = -1.0
        self.other_ref_speeds: tuple[float, ...] = ()
        self.delay_left = -1.0
        # The car's front must not have reached line_x, or its rear must have passed far_x.
        self.line_x = plan.kerb_xy_m[0] - self.r - 0.3
        self.far_x = plan.kerb_xy_m[0] + self.r + 0.3
        self._shelter_corner_x = scene.bus_stop_far_x_m + self.r + 0.25
        self._clear_y = scene.bus_stop_back_y_m - self.r - 0.05

    def appear(self, start_xy_m: tuple[float, float]) -> None:
        """Become present at ``start_xy_m``, already walking towards the kerb."""
        self.x, self.y = start_xy_m
        kx, ky = self.plan.kerb_xy_m
        self.path = [(kx, ky)]
        if self.x < self._shelter_corner_x:
            # Walk out along the back of the shelter, clear of it, before turning to the kerb.
            self.path.insert(0, (self._shelter_corner_x, min(self.y + 0.2, self._clear_y)))
        self.present = True
        self.phase = _APPROACH
        self.speed = self.plan.walk_speed_mps
        tx, ty = self.path[0]
        self.heading = math.atan2(ty - self.y, tx - self.x)

    def _gap_ok(self, front_x: float, rear_x: float, car_speed: float, gap_s: float, extra_s: float) -> bool:
        if rear_x > self.far_x:
            return True
        if front_x > self.line_x:
            return False
        if car_speed < 0.3:
            return True
        return (self.line_x - front_x) / car_speed - extra_s > gap_s

    def _car_yielding(self, front_x: float, car_speed: float, car_accel: float, ref_speed: float) -> bool:
        """The car visibly slows for the pedestrian: nearly stopped before the crossing line, or
        braking, well below its arrival speed, still >= 2 s away and able to stop comfortably."""
        room = self.line_x - front_x - 1.0
        if room <= 0:
            return False
        if car_speed < 1.0:
            return True
        return (
            car_speed < self.slowed_ratio * ref_speed
            and car_accel < -0.5
            and room / car_speed > 2.0
            and car_speed * car_speed / (2.0 * room) < 3.0
        )

    def _remaining(self) -> float:
        d, px, py = 0.0, self.x, self.y
        for tx, ty in self.path:
            d += math.hypot(tx - px, ty - py)
            px, py = tx, ty
        return d

    def advance(
        self,
        front_x: float,
        rear_x: float,
        car_speed: float,
        car_accel: float,
        others: tuple[tuple[float, float, float, float], ...] = (),
    ) -> None:
        """Advance one step, seeing the car's current front/rear x [m], speed [m/s], accel [m/s^2].

        ``others`` holds the same four numbers for every other human-driven car (either lane): the
        pedestrian goes only when each car leaves the gap or (waiting) visibly yields.
        """
        if not self.present:
            return
        dt, plan = self.dt, self.plan
        if self.phase == _APPROACH:
            dist = self._remaining()
            target_speed = plan.walk_speed_mps
            if plan.behaviour == "cross" and not self.committed:
                v = max(self.speed, 0.1)
                if dist <= v * v / (2 * self.accel) + 0.4:
                    self.committed = self._gap_ok(front_x, rear_x, car_speed, plan.gap_s, dist / v) and all(
                        self._gap_ok(f, b, s, plan.gap_s, dist / v) for f, b, s, _ in others
                    )
            if not self.committed:
                # Brake to arrive at rest: the remaining distance shrinks to 0 in finitely many steps.
                target_speed = min(target_speed, math.sqrt(2 * self.accel * dist))
            self.speed = _approach(self.speed, target_speed, self.accel * dt)
            step = self.speed * dt
            while step > 0 and self.path:
                tx, ty = self.path[0]
                seg = math.hypot(tx - self.x, ty - self.y)
                if seg <= step:
                    self.x, self.y = tx, ty
                    step -= seg
                    self.path.pop(0)
                else:
                    self.heading = math.atan2(ty - self.y, tx - self.x)
                    self.x += step * (tx - self.x) / seg
                    self.y += step * (ty - self.y) / seg
                    step = 0.0
            if not self.path:
                self.x, self.y = plan.kerb_xy_m
                self.path = []
                self.heading = math.pi / 2
                if self.committed:
                    self.phase = _CROSSING
                    self.y += step
                else:
                    self.phase = _KERB
                    self.speed = 0.0
                    self.car_ref_speed = car_speed
                    self.other_ref_speeds = tuple(o[2] for o in others)
        elif self.phase == _KERB:
            if plan.behaviour == "stand":
                return
            wait = plan.behaviour == "wait"
            go = self._gap_ok(front_x, rear_x, car_speed, plan.gap_s, 0.0) or (
                wait and self._car_yielding(front_x, car_speed, car_accel, self.car_ref_speed)
            )
            if go and others:
                go = all(
                    self._gap_ok(f, b, s, plan.gap_s, 0.0) or (wait and self._car_yielding(f, s, a, ref))
                    for (f, b, s, a), ref in zip(others, self.other_ref_speeds, strict=True)
                )
            if self.delay_left < 0:
                if go:
                    self.delay_left = plan.start_delay_s if plan.behaviour == "wait" else 0.5 * plan.start_delay_s
            elif not go:
                self.delay_left = -1.0  # a last look before stepping off: the gap has closed
            else:
                self.delay_left -= dt
                if self.delay_left <= 0:
                    self.phase = _CROSSING
        else:
            self.speed = _approach(self.speed, plan.cross_speed_mps, self.accel * dt)
            self.heading = math.pi / 2
            self.y += self.speed * dt


def _approach(value: float, target: float, max_step: float) -> float:
    if value < target:
        return min(target, value + max_step)
    return max(target, value - max_step)
