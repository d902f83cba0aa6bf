"""The closed loop: causality (only the oracle reads the truth), determinism, the ego's sensors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pasmap.sim.closed_loop as closed_loop
from pasmap.evaluation.bootstrap import paired_difference, wilson_interval
from pasmap.experiments.driving.metrics import trial_metrics
from pasmap.experiments.driving.policies import make_policy, mapper_config_for
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.pipeline import GridSpec, MappingConfig, driver_grid
from pasmap.planning import PlannerConfig
from pasmap.raycast import first_hit_distances, segments_from_rectangles, sweep_segment_distances
from pasmap.sim import SceneConfig, SceneVariation, StudyConfig
from pasmap.sim.closed_loop import simulate_closed_loop, trial_setups
from pasmap.sim.closed_loop_tracker import OnlineTrack
from pasmap.sim.scene import draw_scene
from pasmap.tracking import TrackerConfig, estimate_track, measure_positions, track_rng

STUDY = StudyConfig(n_trials=10, max_duration_s=8.0)


@pytest.fixture(scope="module")
def models():
    """A small calibrated model on random maps of the right driver-grid shape (any fitted model will do)."""
    rng = np.random.default_rng(0)
    shape = driver_grid(GridSpec(), 4.5).shape
    model = PeopleAsSensors(ImputationConfig(n_actions=3, fuse_cells="hidden", hidden_prior="base_rate")).fit(
        rng.normal(size=(60, 21)), rng.random((60, *shape)) < 0.05
    )
    return {"people_as_sensors": model, "map_prior": model, "best": model}


def _setup_with_pedestrian():
    return next(s for s in trial_setups(STUDY, 3) if s.behaviour == "cross")


def _drive(policy_name, models, setup, tau=None):
    policy = make_policy(policy_name, tau, models, mapper_config_for(MappingConfig()), PlannerConfig())
    return simulate_closed_loop(STUDY, setup, policy)


def test_trial_setups_are_the_open_loop_study():
    from pasmap.sim.simulate import assign_behaviours

    setups = trial_setups(STUDY, 5)
    seq = np.random.SeedSequence(5)
    seq.spawn(STUDY.n_trials)
    assert [s.behaviour for s in setups] == assign_behaviours(STUDY, np.random.default_rng(seq.spawn(1)[0]))
    assert [s.subject.subject_id for s in setups] == [i % 5 for i in range(10)]


def test_online_tracker_equals_the_batch_filter():
    config = TrackerConfig()
    t = np.arange(120) / 30.0
    xy = np.column_stack([4.0 * t + 0.4 * t**2, np.full(t.size, -1.75)])
    batch = estimate_track(t, measure_positions(xy, config, track_rng(config, "trial_0007")), config)
    online = OnlineTrack(config, "trial_0007")
    reports = [online.measure(float(tt), float(x), float(y)) for tt, (x, y) in zip(t, xy, strict=True)]
    assert reports[0] is None
    got = np.array(reports[1:])
    np.testing.assert_allclose(got[:, 0], batch.xy_m[1:, 0], atol=1e-9)
    np.testing.assert_allclose(got[:, 1], batch.xy_m[1:, 1], atol=1e-9)
    np.testing.assert_allclose(got[:, 2], batch.speed_mps[1:], atol=1e-9)
    np.testing.assert_allclose(got[:, 3], batch.accel_mps2[1:], atol=1e-9)
    np.testing.assert_allclose(got[:, 4], batch.speed_sigma_mps[1:], atol=1e-9)


def test_culled_sweep_equals_the_brute_force_ray_cast():
    rng = np.random.default_rng(1)
    angles = -np.pi + 2 * np.pi / 1440 * np.arange(1440)
    for _ in range(10):
        scene, _ = draw_scene(SceneConfig(), SceneVariation(), rng)
        corners = np.array([o.corners_xy_m() for o in scene.static_obstacles()])
        car = np.array(
            [
                [[x + 2.25, y + 0.9], [x - 2.25, y + 0.9], [x - 2.25, y - 0.9], [x + 2.25, y - 0.9]]
                for x, y in [(rng.uniform(20, 70), -1.75)]
            ]
        )
        segments = segments_from_rectangles(np.concatenate([corners, car]))
        origin = np.array([rng.uniform(10, 70), 1.75])
        brute = first_hit_distances(origin, np.cos(angles), np.sin(angles), segments, np.zeros((0, 3)))
        np.testing.assert_array_equal(sweep_segment_distances(origin, 1440, segments), brute)


class _Spy:
    """Stands in for GroundTruth: counts every read of a field."""

    reads = 0

    def __init__(self, pedestrian_xy_m, pedestrian_radius_m, vehicle_boxes_m):
        self._values = {
            "pedestrian_xy_m": pedestrian_xy_m,
            "pedestrian_radius_m": pedestrian_radius_m,
            "vehicle_boxes_m": vehicle_boxes_m,
        }

    def __getattr__(self, name):
        values = object.__getattribute__(self, "_values")
        if name in values:
            _Spy.reads += 1
            return values[name]
        raise AttributeError(name)


@pytest.mark.parametrize("policy", ["ignore_occlusions", "phantom", "people_as_sensors"])
def test_no_policy_but_the_oracle_reads_the_truth(monkeypatch, models, policy):
    setup = _setup_with_pedestrian()
    clean = _drive(policy, models, setup, tau=0.2)
    monkeypatch.setattr(closed_loop, "GroundTruth", _Spy)
    _Spy.reads = 0
    spied = _drive(policy, models, setup, tau=0.2)
    assert _Spy.reads == 0
    np.testing.assert_array_equal(spied.ego_x_m, clean.ego_x_m)

    _Spy.reads = 0
    _drive("oracle", models, setup)
    assert _Spy.reads > 0


def test_a_poisoned_truth_changes_the_oracle_only(monkeypatch, models):
    setup = _setup_with_pedestrian()
    real = closed_loop.GroundTruth
    clean = {p: _drive(p, models, setup) for p in ("oracle", "ignore_occlusions")}

    def poisoned(pedestrian_xy_m, pedestrian_radius_m, vehicle_boxes_m):
        # A pedestrian standing in the ego's lane 15 m ahead of wherever it is: NaN-free, and
        # impossible to ignore for a policy that reads it.
        return real((float(closed_loop_state["ego_x"]) + 15.0, 1.75), pedestrian_radius_m, vehicle_boxes_m)

    closed_loop_state = {"ego_x": 0.0}
    original = closed_loop.EgoSensors

    def sensors(*args, **kwargs):
        closed_loop_state["ego_x"] = args[1]
        return original(*args, **kwargs)

    monkeypatch.setattr(closed_loop, "EgoSensors", sensors)
    monkeypatch.setattr(closed_loop, "GroundTruth", poisoned)
    dirty = {p: _drive(p, models, setup) for p in ("oracle", "ignore_occlusions")}
    np.testing.assert_array_equal(dirty["ignore_occlusions"].ego_x_m, clean["ignore_occlusions"].ego_x_m)
    assert dirty["oracle"].ego_x_m[-1] < clean["oracle"].ego_x_m[-1] - 1.0  # it stopped for the phantom truth


def test_closed_loop_trials_are_deterministic(models):
    setup = _setup_with_pedestrian()
    a = _drive("people_as_sensors", models, setup, tau=0.2)
    b = _drive("people_as_sensors", models, setup, tau=0.2)
    for name in ("ego_x_m", "ego_speed_mps", "ego_accel_mps2", "pedestrian_xy_m"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert trial_metrics(a, 8.0) == trial_metrics(b, 8.0)


def test_metrics_of_a_hand_made_collision():
    """A trial built by hand: the ego drives through a standing pedestrian."""
    n = 100
    t = np.arange(n) / 30.0
    ego_x = 5.0 * t
    trial = closed_loop.ClosedLoopTrial(
        "trial_x",
        "subject_0",
        "stand",
        t,
        ego_x,
        np.full(n, 5.0),
        np.zeros(n),
        0.0,
        4.5,
        1.8,
        5.0,
        np.tile([10.0, 0.5], (n, 1)),
        np.ones(n, dtype=bool),
        0.3,
        {},
        {},
        math.nan,
        0.0,
        4.0,
        "{}",
    )
    m = trial_metrics(trial, 20.0)
    assert m["collision"] and not m["near_miss"] and m["timed_out"] and m["time_to_pass_s"] == 20.0
    # In the path from the start (7.45 m ahead at 5 m/s); the last moment before contact is < 1 step away.
    assert 0.0 <= m["min_ttc_s"] < 1.0 / 30.0
    assert m["min_distance_m"] == 0.0


def test_wilson_interval_and_paired_difference():
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)  # the rule-of-three-like upper bound
    lo, hi = wilson_interval(10, 20)
    assert (lo, hi) == pytest.approx((0.2993, 0.7007), abs=1e-4)
    mean, lo, hi = paired_difference([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 100, 0)
    assert (mean, lo, hi) == (0.0, 0.0, 0.0)


def test_hand_made_multiple_threat_trial(models):
    """The reference street, a driver who always yields, a pedestrian who steps out in front of it,
    the ego 10 m behind in the next lane, hidden from the pedestrian by the stopped car: the ego
    that ignores occlusions meets the pedestrian in a near miss (TTC <= 1.5 s), the oracle does not.
    """
    import dataclasses

    from pasmap.sim import PedestrianParams, default_subjects
    from pasmap.sim.closed_loop import TrialSetup

    subject = dataclasses.replace(
        default_subjects()[2],
        yield_probability=1.0,
        speed_up_probability=0.0,
        caution_probability=0.0,
        distraction_probability=0.0,
    )
    study = StudyConfig(
        n_trials=1,
        n_subjects=1,
        subjects=(subject,),
        scene_variation=None,
        max_duration_s=20.0,
        pedestrian=PedestrianParams(hurried_fraction=0.0, walk_speed_range_mps=(1.4, 1.4), bold_gap_range_s=(2.0, 2.0)),
        appearance_time_to_crosswalk_range_s=(4.0, 4.0),
        ego_gap_range_m=(10.0, 10.0),
    )
    setup = TrialSetup(0, subject, "cross", np.random.SeedSequence(0))
    got = {}
    for name in ("oracle", "ignore_occlusions"):
        policy = make_policy(name, None, models, mapper_config_for(MappingConfig()), PlannerConfig())
        got[name] = trial_metrics(simulate_closed_loop(study, setup, policy), 20.0)
    assert not got["oracle"]["collision"] and not got["oracle"]["near_miss"]
    assert got["ignore_occlusions"]["near_miss"]
    assert got["ignore_occlusions"]["min_ttc_s"] < got["oracle"]["min_ttc_s"]
