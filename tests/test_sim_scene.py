"""The street varies per trial within documented ranges (issue 7), and the fixed street stays."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.sim import (
    SceneConfig,
    SceneVariation,
    StudyConfig,
    default_subjects,
    draw_scene,
    scene_from_episode,
    simulate_study,
    simulate_trial,
)

VAR = SceneVariation()
BASE = SceneConfig()


def _inside(value: float, interval: tuple[float, float]) -> bool:
    return interval[0] - 1e-9 <= value <= interval[1] + 1e-9


@pytest.fixture(scope="module")
def scenes() -> list[tuple[SceneConfig, float]]:
    rng = np.random.default_rng(0)
    return [draw_scene(BASE, VAR, rng) for _ in range(2000)]


def test_drawn_parameters_lie_in_the_documented_ranges(scenes) -> None:
    for scene, offset in scenes:
        w = scene.lane_width_m
        assert _inside(w, VAR.lane_width_range_m)
        assert scene.right_kerb_y_m == pytest.approx(-w) and scene.left_edge_y_m == pytest.approx(w)
        assert abs(offset) <= VAR.lane_offset_max_m + 1e-12
        assert abs(offset) <= (w - BASE.vehicle_width_m) / 2 + 1e-12  # the car stays in its lane
        assert _inside(scene.crosswalk_width_m, VAR.crosswalk_width_range_m)
        assert scene.crosswalk_center_x_m == BASE.crosswalk_center_x_m
        assert _inside(scene.bus_stop_length_m, VAR.shelter_length_range_m)
        assert _inside(scene.bus_stop_depth_m, VAR.shelter_depth_range_m)
        assert _inside(scene.bus_stop_kerb_setback_m, VAR.shelter_kerb_setback_range_m)
        gap = scene.crosswalk_near_x_m - scene.bus_stop_far_x_m
        assert _inside(gap, VAR.shelter_gap_range_m)
        # The facade keeps 1.5 m of sidewalk behind the shelter (and clears a parked car's lay-by).
        facade_y = scene.right_kerb_y_m - scene.building_setback_m
        assert scene.bus_stop_back_y_m - facade_y >= 1.5 - 1e-9
        assert scene.building_setback_m >= VAR.building_setback_range_m[0] - 1e-9
        car = scene.parked_car()
        if car is not None:
            assert car.center_x_m + car.length_m / 2 < scene.bus_stop_center_x_m - scene.bus_stop_length_m / 2
            front_gap = scene.bus_stop_center_x_m - scene.bus_stop_length_m / 2 - (car.center_x_m + 2.25)
            assert _inside(front_gap, VAR.parked_car_gap_range_m)
            assert car.center_y_m + car.width_m / 2 < scene.right_kerb_y_m  # off the road


def test_parameters_spread_over_their_ranges(scenes) -> None:
    """Not stuck at one value: each drawn quantity covers most of its interval."""
    for values, interval in (
        ([s.lane_width_m for s, _ in scenes], VAR.lane_width_range_m),
        ([s.crosswalk_width_m for s, _ in scenes], VAR.crosswalk_width_range_m),
        ([s.bus_stop_length_m for s, _ in scenes], VAR.shelter_length_range_m),
        ([s.bus_stop_kerb_setback_m for s, _ in scenes], VAR.shelter_kerb_setback_range_m),
        ([s.crosswalk_near_x_m - s.bus_stop_far_x_m for s, _ in scenes], VAR.shelter_gap_range_m),
    ):
        span = interval[1] - interval[0]
        assert np.ptp(values) > 0.9 * span
    parked = np.mean([s.parked_car() is not None for s, _ in scenes])
    assert abs(parked - VAR.parked_car_probability) < 0.04
    offsets = np.array([o for _, o in scenes])
    assert abs(offsets.std() - VAR.lane_offset_sd_m) < 0.02


def test_facades_are_blocks_separated_by_gaps_of_documented_length(scenes) -> None:
    lo, hi = BASE.building_span_x_m
    for scene, _ in scenes[:300]:
        blocks = scene.buildings()
        for side_y, gaps in (
            (scene.right_kerb_y_m - scene.building_setback_m - 1.5, scene.right_facade_gaps_x_m),
            (scene.left_edge_y_m + scene.building_setback_m + 1.5, scene.left_facade_gaps_x_m),
        ):
            side = sorted(
                (b.center_x_m - b.length_m / 2, b.center_x_m + b.length_m / 2)
                for b in blocks
                if b.center_y_m == pytest.approx(side_y)
            )
            assert len(side) >= 2 and gaps
            assert all(_inside(g0, VAR.facade_gap_span_x_m) for g0, _ in gaps)
            assert side[0][0] == pytest.approx(lo) or gaps[0][0] <= lo
            for (_, a1), (b0, _) in zip(side[:-1], side[1:], strict=True):
                assert _inside(b0 - a1, VAR.facade_gap_length_range_m)  # a gap between blocks
            for a0, a1 in side[1:-1]:
                assert _inside(a1 - a0, VAR.facade_block_length_range_m)
            assert side[-1][1] <= hi + 1e-9


def test_scene_round_trips_through_json(scenes) -> None:
    for scene, _ in scenes[:50]:
        assert SceneConfig.from_json(scene.to_json()) == scene


def test_no_variation_keeps_the_fixed_street() -> None:
    cfg = StudyConfig(n_trials=10, scene_variation=None)
    for ep in simulate_study(cfg, seed=0):
        assert scene_from_episode(ep) == BASE
        assert ep.static_obstacles == (BASE.bus_stop(), *BASE.buildings())
        assert len(BASE.buildings()) == 2
        assert np.all(ep.observed.xy_m[:, 1] == BASE.right_lane_center_y_m)


def test_the_static_map_is_not_a_function_of_the_distance_to_the_crosswalk() -> None:
    """Across trials the shelter sits at different places relative to the crosswalk and the
    driver's lane: its position in the driver's frame at a given distance differs."""
    eps = simulate_study(StudyConfig(n_trials=60), seed=0)
    rel = []
    for ep in eps:
        shelter = ep.static_obstacles[0]
        near = scene_from_episode(ep).crosswalk_near_x_m
        rel.append((near - shelter.center_x_m, ep.observed.xy_m[0, 1] - shelter.center_y_m))
    rel = np.array(rel)
    assert np.ptp(rel[:, 0]) > 3.0 and np.ptp(rel[:, 1]) > 1.5


def test_scene_is_drawn_from_the_trial_generator() -> None:
    cfg = StudyConfig()
    subject = default_subjects()[0]
    a = simulate_trial(cfg, subject, "none", np.random.default_rng(5), 0)
    b = simulate_trial(cfg, subject, "none", np.random.default_rng(5), 0)
    c = simulate_trial(cfg, subject, "none", np.random.default_rng(6), 0)
    assert a.labels["scene"] == b.labels["scene"] != c.labels["scene"]
    assert a.static_obstacles == b.static_obstacles != c.static_obstacles


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"lane_width_range_m": (3.6, 3.0)}, "lane_width_range_m"),
        ({"parked_car_probability": 1.5}, "parked_car_probability"),
        ({"lane_offset_sd_m": -0.1}, "lane_offset"),
        ({"crosswalk_width_range_m": (1.0, 3.0)}, "crosswalk_width_range_m"),
    ],
)
def test_invalid_variation_raises(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SceneVariation(**kwargs)


def test_invalid_scene_extras_raise() -> None:
    with pytest.raises(ValueError, match="gap"):
        SceneConfig(right_facade_gaps_x_m=((10.0, 5.0),))
    with pytest.raises(ValueError, match="parked car"):
        SceneConfig(parked_car_center_x_m=54.0)  # would stand in the shelter
