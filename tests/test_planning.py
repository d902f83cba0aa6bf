"""The speed planner against closed forms: stopping distance, a wall of p = 1, no risk at all."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pasmap.grid import GridGeometry
from pasmap.lidar import CellState
from pasmap.logodds import log_odds_from_probability
from pasmap.online import MapEstimate
from pasmap.planning import (
    PlannerConfig,
    SpeedPlanner,
    first_conflict_distance_m,
    idm_free_acceleration_mps2,
    risk_sources_from_estimate,
    safe_speed_mps,
    stopping_distance_m,
)
from pasmap.planning.speed_planner import admissible_speed_mps


def _estimate(ego_x: float, hidden_p: dict[tuple[int, int], float], size: int = 80) -> MapEstimate:
    """A world grid (1 m cells, origin at (0, -40)) seen free everywhere but the given hidden cells."""
    geometry = GridGeometry((0.0, -size / 2), 1.0, (size, size))
    states = np.full((size, size), CellState.FREE, dtype=np.int8)
    log_odds = np.full((size, size), float(log_odds_from_probability(0.1)))
    for (row, col), p in hidden_p.items():
        states[row, col] = CellState.UNKNOWN
        log_odds[row, col] = float(log_odds_from_probability(p))
    return MapEstimate(0.0, geometry, log_odds, log_odds.copy(), states, (), (ego_x, 0.0, 0.0))


@given(st.floats(0.0, 30.0), st.floats(0.5, 8.0), st.floats(0.0, 2.0))
def test_stopping_distance_is_the_closed_form_and_safe_speed_its_inverse(v, b, tr):
    assert stopping_distance_m(v, b, tr) == pytest.approx(v * v / (2 * b) + v * tr, rel=1e-12, abs=1e-12)
    d = stopping_distance_m(v, b, tr)
    assert safe_speed_mps(d, b, tr) == pytest.approx(v, rel=1e-9, abs=1e-9)


def test_stopping_distance_matches_integrated_braking():
    """Constant speed for t_r, then constant deceleration b, integrated finely: v^2 / 2b + v t_r."""
    v0, b, tr, dt = 6.0, 3.4, 0.5, 1e-5
    x, v, t = 0.0, v0, 0.0
    while v > 0:
        a = 0.0 if t < tr else -b
        x += v * dt + 0.5 * a * dt * dt
        v += a * dt
        t += dt
    assert x == pytest.approx(stopping_distance_m(v0, b, tr), abs=1e-3)


def test_no_risk_reaches_the_desired_speed():
    planner = SpeedPlanner(PlannerConfig())
    v, dt = 2.0, 1 / 30
    for _ in range(int(40 / dt)):
        plan = planner.plan_sources(np.zeros((0, 2)), 0.0, (0.0, 0.0, 0.0), v, 5.5)
        assert math.isinf(plan.conflict_distance_m) and math.isinf(plan.safe_speed_mps)
        v += plan.accel_mps2 * dt
    assert v == pytest.approx(5.5, abs=0.02)
    assert idm_free_acceleration_mps2(5.5, 5.5, 1.5) == 0.0


@pytest.mark.parametrize("rule", ["map", "phantom"])
def test_a_wall_of_p_one_stops_the_ego_before_it(rule):
    """Hidden cells with p = 1 across the road at x in [40, 41): the ego stops before the wall."""
    config = PlannerConfig(hidden_rule=rule, risk_threshold=0.5 if rule == "phantom" else 0.9)
    planner = SpeedPlanner(config)
    wall = {(row, 40): 0.97 for row in range(30, 50)}  # y in [-10, 10)
    x, v, dt = 5.0, 6.0, 1 / 30
    estimate = _estimate(x, wall)
    for _ in range(int(15 / dt)):
        # The grid does not move with the ego here: only its pose does.
        estimate = MapEstimate(
            0.0,
            estimate.geometry,
            estimate.log_odds,
            estimate.standard_log_odds,
            estimate.cell_states,
            (),
            (x, 0.0, 0.0),
        )
        plan = planner.plan(estimate, v, 6.0)
        a = plan.accel_mps2
        if v + a * dt < 0:
            x += v * v / (-2 * a) if a < 0 else 0.0
            v = 0.0
        else:
            x += v * dt + 0.5 * a * dt * dt
            v += a * dt
        assert x + config.ego_length_m / 2 < 40.0
    assert v < 0.05
    # It stops no further than margin + reach at rest (+ half a cell) before the wall's face.
    front = x + config.ego_length_m / 2
    reach_at_rest = config.pedestrian_speed_mps * config.reaction_time_s + 0.5
    assert 40.0 - front <= config.stop_margin_m + reach_at_rest + 0.5 + 0.3


def test_below_tau_the_wall_is_ignored_and_seen_cells_never_count():
    planner = SpeedPlanner(PlannerConfig(hidden_rule="map", risk_threshold=0.5))
    wall = {(row, 40): 0.3 for row in range(30, 50)}
    assert risk_sources_from_estimate(_estimate(5.0, wall), "map", 0.5).shape == (0, 2)
    assert risk_sources_from_estimate(_estimate(5.0, wall), "phantom", 0.5).shape == (20, 2)
    assert risk_sources_from_estimate(_estimate(5.0, wall), "free", 0.01).shape == (0, 2)
    plan = planner.plan(_estimate(5.0, wall), 5.0, 5.0)
    assert math.isinf(plan.safe_speed_mps)


def test_limit_equals_safe_speed_for_a_source_on_the_path():
    """A source on the path at distance u: the limit solves u - R(v) - margin = v^2 / 2b + v t_r."""
    config = PlannerConfig()
    u = 25.0
    sources = np.array([[config.ego_length_m / 2 + u, 0.0]])
    v = admissible_speed_mps(sources, 0.0, (0.0, 0.0, 0.0), config)
    b, tr, vp = config.comfort_decel_mps2, config.reaction_time_s, config.pedestrian_speed_mps
    # v^2 / 2b + v (t_r + v_p / b) - (u - margin - v_p t_r) = 0
    qa, qb, qc = 1 / (2 * b), tr + vp / b, -(u - config.stop_margin_m - vp * tr)
    expected = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    assert v == pytest.approx(expected, rel=1e-6)
    # With the reach frozen at that speed, the limit is safe_speed of s* - margin.
    s_star = first_conflict_distance_m(sources, 0.0, (0.0, 0.0, 0.0), v, config)
    assert safe_speed_mps(s_star - config.stop_margin_m, b, tr) == pytest.approx(v, rel=1e-6)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 30.0), st.floats(0.0, 8.0), st.floats(0.0, 12.0))
@example(0.0, 3.21875, 3.0)  # the limit is this source's reach speed (the rule's boundary)
@example(0.0, 1.5, 0.0)  # at the bumper, its reach at rest just touching the path's edge
def test_the_limit_keeps_the_rule(u, lateral, v_probe):
    """At any speed below a positive limit, either no reach or a stop before s* is possible.

    The limit is a supremum: where it is a source's reach speed, at that very speed the source
    just touches the path's edge (reach equal to its distance, s* = u), so the probe stays a
    relative 1e-9 below it.
    """
    config = PlannerConfig()
    band = config.ego_width_m / 2 + config.pedestrian_radius_m + config.lateral_margin_m
    sources = np.array([[config.ego_length_m / 2 + u, band + lateral]])
    limit = admissible_speed_mps(sources, 0.5, (0.0, 0.0, 0.0), config)
    if limit == 0.0:  # a source at the bumper: no speed keeps the rule
        at_rest = first_conflict_distance_m(sources, 0.5, (0.0, 0.0, 0.0), 0.0, config)
        if math.isinf(at_rest):
            # The supremum again: standing still, the source's reach just touches the path's
            # edge (no conflict); any motion puts it on the bumper.
            assert lateral == pytest.approx(config.pedestrian_speed_mps * config.reaction_time_s + 0.5, abs=1e-9)
            moving = first_conflict_distance_m(sources, 0.5, (0.0, 0.0, 0.0), 1e-9, config)
            assert moving < config.stop_margin_m + 1e-9
        else:
            assert at_rest < config.stop_margin_m + 1e-9
        return
    v = min(v_probe, limit * (1.0 - 1e-9))
    s_star = first_conflict_distance_m(sources, 0.5, (0.0, 0.0, 0.0), v, config)
    if math.isfinite(s_star):
        needed = stopping_distance_m(v, config.comfort_decel_mps2, config.reaction_time_s)
        assert needed <= s_star - config.stop_margin_m + 1e-6


def test_config_is_checked():
    with pytest.raises(ValueError, match="risk_threshold"):
        PlannerConfig(risk_threshold=0.0)
    with pytest.raises(ValueError, match="hidden_rule"):
        PlannerConfig(hidden_rule="maybe")
    with pytest.raises(ValueError, match="comfort_decel"):
        PlannerConfig(comfort_decel_mps2=9.0)


def _limit_of_every_source(sources: np.ndarray, radius: np.ndarray, config: PlannerConfig) -> float:
    """The speed limit by brute force: every source ahead within the horizon bisected (numpy, all at once)."""
    band = config.ego_width_m / 2 + config.pedestrian_radius_m + config.lateral_margin_m
    u = sources[:, 0] - config.ego_length_m / 2
    d = np.maximum(np.abs(sources[:, 1]) - band, 0.0)
    keep = (u >= 0.0) & (u - d <= config.horizon_m)
    u, d, r = u[keep], d[keep], radius[keep]
    if not u.size:
        return math.inf
    b, tr, vp, m = config.comfort_decel_mps2, config.reaction_time_s, config.pedestrian_speed_mps, config.stop_margin_m

    def slack(v):
        reach = vp * (tr + v / b) + r
        chord = np.sqrt(np.maximum(reach * reach - d * d, 0.0))
        return np.maximum(u - chord, 0.0) - m - (v * v / (2 * b) + v * tr)

    v_reach = b * ((d - r) / vp - tr)
    lo = np.maximum(v_reach, 0.0)
    a, hi = lo.copy(), np.full(u.shape, 40.0)
    for _ in range(30):
        mid = 0.5 * (a + hi)
        good = slack(mid) >= 0.0
        a, hi = np.where(good, mid, a), np.where(good, hi, mid)
    limit = np.where(slack(lo) >= 0.0, a, lo)
    return float(np.where(v_reach >= 40.0, 40.0, limit).min())


def test_the_limit_is_the_smallest_of_every_sources_limit():
    """Bounding and skipping sources finds the very limit that bisecting every source gives."""
    rng = np.random.default_rng(11)
    config = PlannerConfig()
    for n in (1, 2, 5, 20, 80, 300):
        for _ in range(15):
            sources = np.column_stack([rng.uniform(-5.0, 45.0, n), rng.uniform(-12.0, 12.0, n)])
            radius = rng.choice([0.5, 0.4, 0.0], size=n)
            expected = _limit_of_every_source(sources, radius, config)
            assert admissible_speed_mps(sources, radius, (0.0, 0.0, 0.0), config) == expected


def test_cars_along_the_street_remove_the_cells_under_them():
    """Risk cells inside a tracked car's grown footprint are dropped; a car heading along +x and one
    turned a little drop what a plain box test says."""
    estimate = _estimate(5.0, {(row, col): 0.9 for row in range(30, 50) for col in range(10, 40)})
    cars = [(20.0, -2.0, 0.0, 4.5, 1.8), (31.0, 3.0, 0.0, 4.5, 1.8)]
    every = risk_sources_from_estimate(estimate, "map", 0.5)
    got = risk_sources_from_estimate(estimate, "map", 0.5, cars, 0.5)
    under = np.zeros(len(every), dtype=bool)
    for x, y, _, length, width in cars:
        under |= (np.abs(every[:, 0] - x) <= length / 2 + 0.5) & (np.abs(every[:, 1] - y) <= width / 2 + 0.5)
    np.testing.assert_array_equal(got, every[~under])
    assert 0 < under.sum() < len(every)
    turned = risk_sources_from_estimate(estimate, "map", 0.5, [(20.0, -2.0, 1e-3, 4.5, 1.8), cars[1]], 0.5)
    np.testing.assert_array_equal(turned, got)
