"""Drivers slow without a pedestrian too: braking is evidence, not proof (issue 7)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pasmap.sim import StudyConfig, default_subjects, peak_deceleration_mps2, simulate_study
from pasmap.sim.driver import DriverAgent, draw_driver_plan

DT = 1.0 / 30.0


def _brute_force_peak(t: np.ndarray, v: np.ndarray, window_s: float) -> float:
    """Straight from the definition: the mean of the per-step decelerations over every 0.5 s window."""
    accel = np.diff(v) / np.diff(t)
    w = int(round(window_s / DT))
    best = 0.0
    for i in range(len(accel) - w + 1):
        best = max(best, -accel[i : i + w].mean())
    return best


def test_peak_deceleration_closed_forms() -> None:
    t = np.arange(301) * DT
    assert peak_deceleration_mps2(t, np.full(301, 5.0)) == 0.0  # constant speed
    assert peak_deceleration_mps2(t, 1.0 + 0.5 * t) == 0.0  # accelerating only
    # Constant 2 m/s^2 braking from 6 m/s until it stops at t = 3 s.
    assert peak_deceleration_mps2(t, np.maximum(6.0 - 2.0 * t, 0.0)) == pytest.approx(2.0)
    # A 0.2 s pulse of 3 m/s^2: the best 0.5 s window holds all of it, 3 * 0.2 / 0.5 = 1.2.
    a = np.where((t[:-1] >= 1.0 - 1e-9) & (t[:-1] < 1.2 - 1e-9), -3.0, 0.0)
    v = 5.0 + np.concatenate([[0.0], np.cumsum(a * DT)])
    assert peak_deceleration_mps2(t, v) == pytest.approx(1.2)
    # Shorter than the window: no window fits.
    assert peak_deceleration_mps2(t[:10], np.linspace(5, 4, 10)) == 0.0


def test_peak_deceleration_matches_brute_force_on_random_speeds() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(20, 200))
        t = np.arange(n) * DT
        v = np.maximum(5.0 + np.cumsum(rng.normal(0, 0.1, n)), 0.0)
        assert peak_deceleration_mps2(t, v) == pytest.approx(_brute_force_peak(t, v, 0.5), abs=1e-9)


def test_peak_deceleration_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="same shape"):
        peak_deceleration_mps2(np.arange(3.0), np.arange(4.0))
    with pytest.raises(ValueError, match="window_s"):
        peak_deceleration_mps2(np.arange(3.0), np.arange(3.0), window_s=0.0)


@pytest.fixture(scope="module")
def study() -> list:
    return simulate_study(StudyConfig(n_trials=400), seed=0)


def test_hard_braking_is_evidence_not_proof(study: list) -> None:
    """Acceptance (issue 7): at least 10 % of trials without a pedestrian brake harder than
    1 m/s^2 (peak 0.5 s mean deceleration of the true track), and more trials with one do."""
    peak = np.array([peak_deceleration_mps2(ep.time_s, ep.observed.speed_mps) for ep in study])
    ped = np.array([ep.labels["pedestrian"] != "none" for ep in study])
    without, with_ = (peak[~ped] > 1.0).mean(), (peak[ped] > 1.0).mean()
    assert without >= 0.10
    assert with_ > without


def test_slowing_without_a_pedestrian_comes_from_caution_and_distraction(study: list) -> None:
    """Every no-pedestrian trial that brakes harder than 1 m/s^2 had a cautious or a distracted
    driver; without either, the speed-keeping noise alone never does."""
    for ep in study:
        if ep.labels["pedestrian"] != "none":
            continue
        peak = peak_deceleration_mps2(ep.time_s, ep.observed.speed_mps)
        plain = ep.labels["driver_caution"] == "no" and ep.labels["driver_distraction_s"] == "none"
        if plain:
            assert peak < 0.8, ep.episode_id


def test_subjects_without_caution_or_distraction_never_brake_hard() -> None:
    subjects = tuple(
        dataclasses.replace(s, caution_probability=0.0, distraction_probability=0.0) for s in default_subjects()
    )
    eps = simulate_study(StudyConfig(n_trials=100, pedestrian_fraction=0.0, subjects=subjects), seed=1)
    assert max(peak_deceleration_mps2(ep.time_s, ep.observed.speed_mps) for ep in eps) < 0.8


def _drive(plan, subject, cfg, n=None, x0=0.0):
    driver = DriverAgent(subject, plan, cfg)
    x, v, a = x0, plan.initial_speed_mps, 0.0
    xs, vs, accs = [], [], []
    for k in range(n or cfg.n_max_steps - 1):
        xs.append(x)
        vs.append(v)
        a = driver.acceleration(k, x, v, a, None)
        accs.append(a)
        x, v = x + v * DT + 0.5 * a * DT * DT, max(0.0, v + a * DT)
    return np.array(xs), np.array(vs), np.array(accs)


def test_caution_eases_off_before_the_crosswalk_and_resumes_after() -> None:
    cfg = StudyConfig()
    subject = default_subjects()[2]
    base = draw_driver_plan(cfg, subject, np.random.default_rng(0))
    plan = dataclasses.replace(
        base,
        caution_factor=0.7,
        caution_onset_m=30.0,
        distraction_steps=(0, 0),
        recovery_brake_mps2=0.0,
    )
    plain = dataclasses.replace(plan, caution_factor=1.0)
    x0 = 58.0 - 40.0 - 2.25  # front 40 m before the near edge
    xs, vs, _ = _drive(plan, subject, cfg, x0=x0)
    xp, vp, _ = _drive(plain, subject, cfg, x0=x0)
    front = xs + 2.25
    before = front < 58.0 - 30.0
    n_before = int(before.sum())
    assert np.array_equal(vs[:n_before], vp[:n_before])  # identical until the onset
    at_edge = int(np.searchsorted(front, 58.0))
    assert at_edge < len(vs)
    assert vs[at_edge] < 0.85 * vp[at_edge]
    assert vs[at_edge] > 0.6 * plan.initial_speed_mps  # eases off, does not stop


def test_distraction_coasts_then_brakes_briefly() -> None:
    cfg = StudyConfig()
    subject = default_subjects()[0]
    base = draw_driver_plan(cfg, subject, np.random.default_rng(0))
    on, off, n_brake = 30, 75, 15
    plan = dataclasses.replace(
        base,
        caution_factor=1.0,
        distraction_steps=(on, off),
        recovery_brake_mps2=2.0,
        recovery_brake_steps=n_brake,
    )
    _, vs, acc = _drive(plan, subject, cfg, x0=-200.0)  # far from the crosswalk
    # Coasting: the pedal lag settles at -coast_decel_mps2 while the driver looks away.
    assert acc[off - 1] == pytest.approx(-subject.coast_decel_mps2, abs=0.02)
    # The corrective brake approaches 2 m/s^2 through the pedal lag, then the driver recovers.
    assert -acc[off : off + n_brake].min() == pytest.approx(2.0, abs=0.2)
    assert acc[off + n_brake + 60] > -0.5
    assert peak_deceleration_mps2(np.arange(len(vs)) * DT, vs) > 1.0
