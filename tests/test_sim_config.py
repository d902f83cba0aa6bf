"""Configuration checks of the crosswalk simulator: invalid values raise ValueError with a message."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pasmap.sim import SceneConfig, StudyConfig, SubjectParams, default_subjects, simulate_trial
from pasmap.sim.config import PedestrianParams


def test_defaults_are_valid_and_match_the_paper() -> None:
    cfg = StudyConfig()
    assert cfg.n_trials == 1440 and cfg.n_subjects == 5
    assert cfg.dt_s == pytest.approx(1 / 30) and cfg.pedestrian_fraction == 0.5
    assert len(cfg.resolved_subjects()) == 5
    assert [s.subject_id for s in default_subjects()] == [0, 1, 2, 3, 4]
    scene = SceneConfig()
    assert scene.crosswalk_near_x_m == 58.0 and scene.crosswalk_far_x_m == 62.0
    assert scene.bus_stop().length_m == 4.0 and scene.bus_stop().width_m == 1.5
    assert scene.crosswalk().line_heading_rad == pytest.approx(np.pi / 2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_trials": 0}, "n_trials"),
        ({"n_trials": -5}, "n_trials"),
        ({"n_trials": 2.5}, "n_trials"),
        ({"n_subjects": 0}, "n_subjects"),
        ({"n_subjects": 6}, "n_subjects"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"dt_s": -1 / 30}, "dt_s"),
        ({"pedestrian_fraction": 1.5}, "pedestrian_fraction"),
        ({"pedestrian_fraction": -0.1}, "pedestrian_fraction"),
        ({"instructed_speed_range_mps": (6.7, 4.5)}, "instructed_speed_range_mps"),
        ({"ego_gap_range_m": (1.0, 3.0)}, "ego_gap_range_m"),
        ({"min_duration_s": 12.0}, "min_duration_s"),
        ({"accel_bound_mps2": 0.0}, "accel_bound_mps2"),
    ],
)
def test_invalid_study_config_raises(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        StudyConfig(**kwargs)


def test_more_subjects_allowed_when_given() -> None:
    subjects = default_subjects() + (dataclasses.replace(default_subjects()[0], subject_id=5, name="extra"),)
    assert len(StudyConfig(n_subjects=6, subjects=subjects).resolved_subjects()) == 6


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"bus_stop_center_y_m": -3.0}, "sidewalk"),
        ({"bus_stop_center_x_m": 58.0}, "before the crosswalk"),
        ({"right_kerb_y_m": -4.0}, "right_kerb_y_m"),
        ({"crosswalk_width_m": 0.0}, "crosswalk_width_m"),
        ({"vehicle_width_m": 4.0}, "vehicle_width_m"),
        ({"building_setback_m": 2.0}, "behind the bus stop"),
        ({"building_setback_m": -1.0}, "building_setback_m"),
        ({"building_span_x_m": (10.0, 0.0)}, "building_span_x_m"),
    ],
)
def test_invalid_scene_raises(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SceneConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"yield_probability": 1.2}, "yield_probability"),
        ({"reaction_time_s": 0.0}, "reaction_time_s"),
        ({"comfort_decel_mps2": 6.0}, "comfort_decel_mps2"),
        ({"emergency_decel_mps2": 12.0}, "emergency_decel_mps2"),
        ({"max_accel_mps2": 3.0}, "max_accel_mps2"),
        ({"tracking_delay_ratio": 0.0}, "tracking_delay_ratio"),
        ({"slow_factor_range": (0.8, 0.5)}, "slow_factor_range"),
        ({"subject_id": -1}, "subject_id"),
    ],
)
def test_invalid_subject_raises(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(default_subjects()[2], **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"walk_speed_range_mps": (2.0, 1.0)}, "walk_speed_range_mps"),
        ({"radius_m": 0.0}, "radius_m"),
        ({"hurried_fraction": 2.0}, "hurried_fraction"),
        ({"slowed_speed_ratio": 1.0}, "slowed_speed_ratio"),
    ],
)
def test_invalid_pedestrian_params_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PedestrianParams(**kwargs)


def test_unknown_behaviour_raises() -> None:
    with pytest.raises(ValueError, match="behaviour"):
        simulate_trial(StudyConfig(), default_subjects()[0], "dance", np.random.default_rng(0), 0)


def test_subject_params_is_frozen() -> None:
    s: SubjectParams = default_subjects()[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.reaction_time_s = 2.0  # type: ignore[misc]


def test_buildings_face_the_street() -> None:
    scene = SceneConfig()
    right, left = scene.buildings()
    # Facades 5 m behind the kerb / road edge, 3 m deep.
    assert right.center_y_m + right.width_m / 2 == pytest.approx(scene.right_kerb_y_m - 5.0)
    assert left.center_y_m - left.width_m / 2 == pytest.approx(scene.left_edge_y_m + 5.0)
    assert SceneConfig(building_setback_m=0.0).buildings() == ()
