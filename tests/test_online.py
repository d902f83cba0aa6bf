"""The online mapper: the issue's API loop, batch equality, several drivers, memory, bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pasmap.errors import PasmapError
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, Lidar
from pasmap.logodds import log_odds_from_probability
from pasmap.online import (
    MapperConfig,
    OcclusionMapper,
    SensorFrame,
    TrackedAgent,
    frames_from_episode,
)
from pasmap.online.resample import resample_into_world
from pasmap.pipeline import GridSpec, MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study
from pasmap.trajectory import AgentKind, Crosswalk, Episode


def _batch_config() -> MappingConfig:
    fields = {f.name for f in dataclasses.fields(MappingConfig)}
    # The batch pipeline reads the recorded track here (the online adapter then reports the same).
    return MappingConfig(tracker=None) if "tracker" in fields else MappingConfig()  # type: ignore[call-arg]


@pytest.fixture(scope="module")
def study():
    episodes = simulate_study(StudyConfig(n_trials=6), seed=7)
    config = _batch_config()
    frames = [map_episode(e, config) for e in episodes]
    x = np.concatenate([f.features[f.valid_step] for f in frames[:5]])
    y = np.concatenate([f.truth[f.valid_step] for f in frames[:5]])
    models = {
        "calibrated": PeopleAsSensors(ImputationConfig(n_actions=4, fuse_cells="hidden", hidden_prior="base_rate")).fit(
            x, y
        ),
        "paper": PeopleAsSensors(ImputationConfig(n_actions=4)).fit(x, y),
    }
    return episodes, frames, models, config


def test_the_api_loop_of_the_issue(study, tmp_path, monkeypatch):
    episodes, _, models, config = study
    models["calibrated"].save(tmp_path / "model")
    monkeypatch.chdir(tmp_path)
    episode, lidar = episodes[5], config.lidar

    model = PeopleAsSensors.load("model/")
    mapper = OcclusionMapper(model, MapperConfig())
    n = 0
    for frame in frames_from_episode(episode, lidar):
        estimate = mapper.update(frame)
        estimate.probability, estimate.standard, estimate.geometry  # noqa: B018
        n += 1
        assert estimate.probability.shape == estimate.geometry.shape == estimate.standard.shape
        assert np.all((estimate.probability >= 0) & (estimate.probability <= 1))
        seen = ~estimate.hidden  # only hidden cells are changed
        np.testing.assert_array_equal(estimate.probability[seen], estimate.standard[seen])
    assert n == episode.n_steps


@pytest.mark.parametrize("variant", ["calibrated", "paper"])
def test_one_shot_driver_posterior_equals_the_batch_pipeline(study, variant):
    episodes, frames, models, config = study
    model = models[variant]
    episode, batch = episodes[5], frames[5]
    mapper = OcclusionMapper(model, MapperConfig(mode="one_shot", max_drivers=1))
    compared = 0
    for step, frame in enumerate(frames_from_episode(episode, config.lidar)):
        estimate = mapper.update(frame)
        if not batch.valid_step[step]:
            assert estimate.drivers == ()
            continue
        (driver,) = estimate.drivers
        reference = model.posterior(
            batch.features[step][None], batch.cell_states[step][None], config.inverse_sensor_model
        )[0]
        np.testing.assert_allclose(driver.features, batch.features[step], rtol=0, atol=1e-9)
        np.testing.assert_allclose(driver.posterior, reference, rtol=0, atol=1e-9)
        compared += 1
    assert compared > 100


def test_one_shot_world_map_is_the_resampled_driver_posterior(study):
    episodes, frames, models, config = study
    mapper = OcclusionMapper(models["calibrated"], MapperConfig(mode="one_shot", max_drivers=1))
    for step, frame in enumerate(frames_from_episode(episodes[5], config.lidar)):
        estimate = mapper.update(frame)
        if step == 60:
            break
    (driver,) = estimate.drivers
    posterior_lo = log_odds_from_probability(driver.posterior)
    hidden_driver = frames[5].cell_states[60] == CellState.UNKNOWN
    # Driver-frame hidden cells: the posterior itself; resampled, it is what hidden world cells hold.
    lo_hidden = np.where(hidden_driver, posterior_lo, np.nan)
    world, covered = resample_into_world(lo_hidden, driver.geometry, driver.pose, estimate.geometry)
    check = covered & estimate.hidden & ~np.isnan(world)
    assert check.sum() > 50
    np.testing.assert_allclose(estimate.log_odds[check], world[check], atol=1e-9)


def _second_car(episode: Episode, dy_m: float = 3.5, dx_m: float = 6.0) -> Episode:
    other = dataclasses.replace(episode.observed, agent_id="car2", xy_m=episode.observed.xy_m + np.array([dx_m, dy_m]))
    return dataclasses.replace(episode, others=(*episode.others, other))


def test_several_drivers_add_their_evidence(study):
    episodes, _, models, config = study
    episode = _second_car(episodes[5])
    one = OcclusionMapper(models["calibrated"], MapperConfig(mode="one_shot", max_drivers=1))
    two = OcclusionMapper(models["calibrated"], MapperConfig(mode="one_shot", max_drivers=2))
    for step, frame in enumerate(frames_from_episode(episode, config.lidar)):
        e1, e2 = one.update(frame), two.update(frame)
        if step == 40:
            break
    assert len(e1.drivers) == 1 and len(e2.drivers) == 2
    # max_drivers=1 takes the nearest car to the ego: the observed one (the other is 6 m further).
    assert e1.drivers[0].track_id == episode.observed.agent_id
    posts = [
        resample_into_world(d.prior_log_odds + d.evidence_log_odds, d.geometry, d.pose, e2.geometry) for d in e2.drivers
    ]
    priors = [resample_into_world(d.prior_log_odds, d.geometry, d.pose, e2.geometry)[0] for d in e2.drivers]
    both = posts[0][1] & posts[1][1] & e2.hidden
    assert both.sum() > 20
    # The calibrated model's base-rate prior enters once (the mean of the two drivers' priors of
    # the cell), and each driver adds its evidence.
    evidence = [p[0] - q for p, q in zip(posts, priors, strict=True)]
    expected_sum = 0.5 * (priors[0] + priors[1]) + evidence[0] + evidence[1]
    np.testing.assert_allclose(e2.log_odds[both], expected_sum[both], atol=1e-9)
    # Twice the prior would be visibly different: the prior is far from 0.5 here.
    assert np.abs(0.5 * (priors[0] + priors[1]))[both].mean() > 0.5
    ds = OcclusionMapper(models["calibrated"], MapperConfig(mode="one_shot", max_drivers=2, fusion="dempster_shafer"))
    for step, frame in enumerate(frames_from_episode(episode, config.lidar)):
        e3 = ds.update(frame)
        if step == 40:
            break
    from pasmap.online.fusion_rules import dempster_shafer

    expected = dempster_shafer(np.stack([p[0][both] for p in posts]), np.stack([q[both] for q in priors]))
    np.testing.assert_allclose(e3.probability[both], expected, atol=1e-9)


def test_drivers_without_evidence_leave_the_map_prior(study):
    """Two drivers whose evidence is 0: the fused hidden cells stay at the (calibrated) prior."""
    episodes, _, models, config = study
    episode = _second_car(episodes[5])
    for fusion in ("log_odds_sum", "dempster_shafer"):
        mapper = OcclusionMapper(models["calibrated"], MapperConfig(mode="one_shot", max_drivers=2, fusion=fusion))
        mapper.model = _NoEvidence(models["calibrated"])
        for step, frame in enumerate(frames_from_episode(episode, config.lidar)):
            estimate = mapper.update(frame)
            if step == 40:
                break
        assert len(estimate.drivers) == 2
        layers = [
            resample_into_world(d.prior_log_odds, d.geometry, d.pose, estimate.geometry) for d in estimate.drivers
        ]
        both = layers[0][1] & layers[1][1] & estimate.hidden
        assert both.sum() > 20
        np.testing.assert_allclose(estimate.log_odds[both], (0.5 * (layers[0][0] + layers[1][0]))[both], atol=1e-9)


class _NoEvidence:
    """A fitted model whose drivers say nothing: the posterior is the prior."""

    def __init__(self, model: PeopleAsSensors) -> None:
        self._model = model
        self.config = model.config

    def prior_log_odds(self, cell_states, ism):
        return self._model.prior_log_odds(cell_states, ism)

    def posterior(self, features, cell_states, ism):
        return 1.0 / (1.0 + np.exp(-self._model.prior_log_odds(cell_states, ism)))


def test_positions_only_tracks_are_filtered_as_the_batch_pipeline_does(study):
    """No speed reported: the mapper runs the tracker's filter; features equal the batch ones (tracker on)."""
    from pasmap.approach import APPROACH_FEATURES
    from pasmap.online.tracks import TrackBuffer

    episodes, _, models, _ = study
    episode = episodes[5]
    mapping = MappingConfig()  # the tracker on
    batch = map_episode(episode, mapping)
    mapper = OcclusionMapper(models["paper"], MapperConfig(mode="one_shot", max_drivers=1, tracker=mapping.tracker))
    buffer = TrackBuffer(128, mapping.tracker)
    used = 0
    for step, frame in enumerate(frames_from_episode(episode, mapping.lidar, mapping.tracker, positions_only=True)):
        agent = next(a for a in frame.agents if a.track_id == episode.observed.agent_id)
        assert agent.speed_mps is None
        estimate = mapper.update(frame)
        buffer.append(frame.time_s, agent, 0.25)
        drivers = [d for d in estimate.drivers if d.track_id == episode.observed.agent_id]
        assert bool(drivers) == bool(batch.valid_step[step])
        with_summaries = buffer.features(mapping.window, episode.crosswalk, approach=True)
        assert (with_summaries is not None) == bool(batch.valid_step[step])
        if drivers:
            np.testing.assert_allclose(drivers[0].features, batch.features[step], rtol=0, atol=1e-9)
            expected = np.concatenate([batch.features[step], batch.approach_features[step]])
            assert with_summaries is not None and with_summaries.shape == (21 + len(APPROACH_FEATURES),)
            np.testing.assert_allclose(with_summaries, expected, rtol=0, atol=1e-9)
            used += 1
    # The settled start: the first valid step comes later than 0.5 s of history.
    first = int(np.flatnonzero(batch.valid_step)[0])
    assert batch.time_s[first] > batch.time_s[0] + mapping.window.window_s + 0.1
    assert used > 50


def test_a_model_of_the_approach_runs_online_on_the_buffer_history(study):
    episodes, _, _, _ = study
    mapping = MappingConfig()
    frames = [map_episode(e, mapping) for e in episodes[:3]]
    x = np.concatenate([f.model_features("approach")[f.valid_step] for f in frames])
    y = np.concatenate([f.truth[f.valid_step] for f in frames])
    options = ImputationConfig(n_actions=4, fuse_cells="hidden", hidden_prior="base_rate", feature_set="approach")
    model = PeopleAsSensors(options).fit(x, y)
    episode = episodes[5]
    batch = map_episode(episode, mapping)
    mapper = OcclusionMapper(model, MapperConfig(mode="one_shot", max_drivers=1, tracker=mapping.tracker))
    checked = 0
    for step, frame in enumerate(frames_from_episode(episode, mapping.lidar, mapping.tracker, positions_only=True)):
        drivers = mapper.update(frame).drivers
        if drivers and step % 10 == 0:
            np.testing.assert_allclose(drivers[0].features, batch.model_features("approach")[step], rtol=0, atol=1e-9)
            hidden = np.full((1, *batch.geometry.shape), CellState.UNKNOWN, dtype=np.int8)
            expected = model.posterior(
                batch.model_features("approach")[step : step + 1], hidden, mapping.inverse_sensor_model
            )
            lo = log_odds_from_probability(expected[0])
            np.testing.assert_allclose(drivers[0].prior_log_odds + drivers[0].evidence_log_odds, lo, atol=1e-9)
            checked += 1
    assert checked > 5


# --- memory over time, on a hand-made scene ---------------------------------------------------


def _constant_model() -> PeopleAsSensors:
    """One actionlet: every driver gives the same evidence (the base rate) in every frame."""
    rng = np.random.default_rng(0)
    truth = rng.random((60, 20, 30)) < np.linspace(0.05, 0.6, 30)[None, None, :]
    return PeopleAsSensors(ImputationConfig(n_actions=1, hidden_prior="base_rate")).fit(
        rng.normal(size=(60, 21)), truth
    )


LIDAR = Lidar()
CROSSWALK = Crosswalk((60.0, 0.0), math.pi / 2, 3.0)


def _frame(t: float, ranges_m: float = 1.0, agents=None) -> SensorFrame:
    car = TrackedAgent("car", AgentKind.VEHICLE, 10.0, 0.0, 0.0, speed_mps=0.0)
    return SensorFrame(
        t, 0.0, 0.0, 0.0, np.full(LIDAR.n_beams, ranges_m), (car,) if agents is None else agents, CROSSWALK
    )


def test_memory_decays_towards_the_prior_closed_form():
    mapper = OcclusionMapper(_constant_model(), MapperConfig(max_drivers=0))
    first = mapper.update(_frame(0.0, ranges_m=np.inf))  # everything within range seen free
    assert first.cell_states[40, 45] == CellState.FREE
    second = mapper.update(_frame(0.5, ranges_m=1.0))  # now boxed in: hidden beyond 1 m
    assert second.cell_states[40, 45] == CellState.UNKNOWN
    l_free = log_odds_from_probability(0.1)
    lo = log_odds_from_probability(0.12)
    expected = max(math.exp(-0.5 / 1.0) * l_free, lo)  # l0 = 0
    assert second.log_odds[40, 45] == pytest.approx(expected, abs=1e-12)


def test_constant_evidence_accumulates_to_the_one_shot_value_closed_form():
    model = _constant_model()
    filtered = OcclusionMapper(model, MapperConfig())
    one_shot = OcclusionMapper(model, MapperConfig(mode="one_shot"))
    dt, tau = 1 / 30, 1.0
    a = math.exp(-dt / tau)
    lo, hi = log_odds_from_probability(0.12), log_odds_from_probability(0.97)
    k_valid = 0
    for k in range(60):
        f, s = filtered.update(_frame(k * dt)), one_shot.update(_frame(k * dt))
        if not s.drivers:
            continue
        k_valid += 1
        hidden_cov = s.hidden & (s.log_odds != 0)
        target = s.log_odds[hidden_cov]  # l0 + E, constant over frames
        ok = (target > lo) & (target < hi)
        assert ok.sum() > 50
        # Before any evidence the cells decayed to l0 = 0 from nothing: L_k = E (1 - a^k).
        np.testing.assert_allclose(f.log_odds[hidden_cov][ok], target[ok] * (1 - a**k_valid), atol=1e-9)
    assert k_valid > 30


# --- bad input ---------------------------------------------------------------------------------


def _snapshot(mapper: OcclusionMapper):
    buffers = {tid: b.samples().copy() for tid, b in mapper._buffers.tracks.items()}
    memory = None if mapper._log_odds is None else mapper._log_odds.copy()
    return mapper.time_s, memory, mapper._origin_ij, buffers


def _bad_frames():
    good = _frame(1.0)
    bad_kind = TrackedAgent("car", AgentKind.VEHICLE, 10.0, 0.0, 0.0)
    object.__setattr__(bad_kind, "kind", "bicycle")
    return {
        "range length": (dataclasses.replace(good, ranges_m=np.ones(10)), "10"),
        "NaN range": (dataclasses.replace(good, ranges_m=np.full(LIDAR.n_beams, np.nan)), "NaN"),
        "NaN pose": (dataclasses.replace(good, ego_x_m=float("nan")), "ego_x_m"),
        "time backwards": (dataclasses.replace(good, time_s=0.1), "backwards"),
        "unknown kind": (dataclasses.replace(good, agents=(bad_kind,)), "bicycle"),
        "NaN agent": (dataclasses.replace(good, agents=(TrackedAgent("c", "vehicle", float("nan"), 0.0, 0.0),)), "x_m"),
        "duplicate id": (dataclasses.replace(good, agents=(good.agents[0], good.agents[0])), "twice"),
    }


@pytest.mark.parametrize("problem", list(_bad_frames()))
def test_bad_frame_is_refused_and_leaves_the_state(problem):
    frame, words = _bad_frames()[problem]
    mapper = OcclusionMapper(_constant_model(), MapperConfig())
    reference = OcclusionMapper(_constant_model(), MapperConfig())
    for k in range(20):
        mapper.update(_frame(0.3 + k / 30))
        reference.update(_frame(0.3 + k / 30))
    before = _snapshot(mapper)
    with pytest.raises(PasmapError, match=words):
        mapper.update(frame)
    after = _snapshot(mapper)
    assert before[0] == after[0] and before[2] == after[2]
    np.testing.assert_array_equal(before[1], after[1])
    assert before[3].keys() == after[3].keys()
    for tid in before[3]:
        np.testing.assert_array_equal(before[3][tid], after[3][tid])
    nxt = _frame(2.0)
    np.testing.assert_array_equal(mapper.update(nxt).log_odds, reference.update(nxt).log_odds)


def test_unknown_agent_kind_at_construction():
    with pytest.raises(PasmapError, match="unknown agent kind 'bicycle'"):
        TrackedAgent("b", "bicycle", 0.0, 0.0, 0.0)


def test_model_on_another_driver_grid_is_refused():
    with pytest.raises(PasmapError, match="driver grid"):
        OcclusionMapper(_constant_model(), MapperConfig(driver_grid=GridSpec(ahead_m=20.0)))
    with pytest.raises(PasmapError, match="fitted"):
        OcclusionMapper(PeopleAsSensors(), MapperConfig())


def test_world_grid_follows_the_ego_and_keeps_memory():
    mapper = OcclusionMapper(_constant_model(), MapperConfig(max_drivers=0))
    a = mapper.update(_frame(0.0, ranges_m=np.inf))
    moved = dataclasses.replace(_frame(0.1, ranges_m=0.5), ego_x_m=3.0, ego_y_m=-2.0)
    b = mapper.update(moved)
    assert b.geometry.origin_xy_m == (a.geometry.origin_xy_m[0] + 3.0, a.geometry.origin_xy_m[1] - 2.0)
    # The world cell at (10.5, 5.5) was seen free in a; in b it is hidden and remembers it.
    ia, ja = int(5.5 - a.geometry.origin_xy_m[1]), int(10.5 - a.geometry.origin_xy_m[0])
    ib, jb = int(5.5 - b.geometry.origin_xy_m[1]), int(10.5 - b.geometry.origin_xy_m[0])
    assert a.cell_states[ia, ja] == CellState.FREE and b.cell_states[ib, jb] == CellState.UNKNOWN
    assert b.log_odds[ib, jb] == pytest.approx(math.exp(-0.1) * log_odds_from_probability(0.1))


def test_with_the_tracker_online_features_equal_the_batch_ones(study):
    """The adapter reports the Kalman estimate the batch pipeline computes (same noise draws)."""
    episodes, _, models, _ = study
    mapping = MappingConfig()  # the tracker on, as the batch pipeline runs by default
    assert mapping.tracker is not None, "the batch pipeline runs the Kalman tracker by default"
    batch = map_episode(episodes[5], mapping)
    mapper = OcclusionMapper(models["calibrated"], MapperConfig(mode="one_shot", max_drivers=1))
    compared = 0
    for step, frame in enumerate(frames_from_episode(episodes[5], mapping.lidar, tracker=mapping.tracker)):
        estimate = mapper.update(frame)
        if batch.valid_step[step]:
            np.testing.assert_allclose(estimate.drivers[0].features, batch.features[step], rtol=0, atol=1e-9)
            compared += 1
    assert compared > 100


def test_one_driver_evidence_equals_the_fusion_rule_bit_for_bit(study):
    """With one driver the log-odds sum is computed on its block only: the same bytes as the rule
    over the whole world grid, for the drivers of a real episode and for turned and off-grid poses."""
    episodes, frames, models, config = study
    mapper = OcclusionMapper(models["calibrated"], MapperConfig(max_drivers=1))
    rng = np.random.default_rng(2)
    checked = 0
    for step, frame in enumerate(frames_from_episode(episodes[5], config.lidar)):
        estimate = mapper.update(frame)
        if not estimate.drivers or step % 5:
            continue
        (driver,) = estimate.drivers
        x, y, _ = driver.pose
        poses = [driver.pose, (x, y, float(rng.uniform(-math.pi, math.pi))), (x + 45.0, y - 20.0, 0.3)]
        for pose in poses:
            d = dataclasses.replace(driver, pose=pose, evidence_log_odds=rng.normal(size=driver.geometry.shape))
            got = mapper._one_driver_evidence(d, estimate.geometry)
            want = mapper._fused_evidence([d], estimate.geometry)
            assert got.tobytes() == want.tobytes()
            checked += int((want != 0).any())
    assert checked > 10
