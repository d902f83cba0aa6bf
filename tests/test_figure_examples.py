"""Example frames of the figures come from settled tracked windows, never from a tracker's warm-up.

Hand-made trials: the true speed and a tracker's estimate with a start-up transient written out
by hand, so the truth of "settled" does not come from the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.experiments.occupancy.figure_data import example_step
from pasmap.experiments.occupancy.plots import actionlet_tick_labels
from pasmap.experiments.settled_steps import SettledRule, settled_steps
from pasmap.grid import GridGeometry
from pasmap.lidar import CellState
from pasmap.pipeline import EpisodeFrames
from pasmap.trajectory import AgentKind, Crosswalk, Episode, Track

DT_S = 0.1
WINDOW_S = 0.5


def _trial(
    true_speed: np.ndarray, tracked_speed: np.ndarray, tracked_accel: np.ndarray
) -> tuple[Episode, EpisodeFrames]:
    """A one-car trial with a pedestrian hidden in its single pedestrian cell at every step."""
    n = true_speed.size
    t = np.arange(n) * DT_S
    x = np.concatenate([[0.0], np.cumsum(true_speed[1:] * DT_S)])
    car = Track(
        "car",
        AgentKind.VEHICLE,
        np.column_stack([x, np.zeros(n)]),
        np.zeros(n),
        true_speed,
        np.ones(n, dtype=bool),
        4.5,
        1.8,
    )
    ego = Track(
        "ego",
        AgentKind.VEHICLE,
        np.column_stack([x - 10, np.zeros(n)]),
        np.zeros(n),
        true_speed,
        np.ones(n, dtype=bool),
        4.5,
        1.8,
    )
    episode = Episode(
        "hand_made", t, car, ego, (), (), Crosswalk((40.0, 0.0), np.pi / 2, 3.0), "g", {"driver_response": "speed_up"}
    )
    truth = np.zeros((n, 1, 2), dtype=bool)
    truth[:, 0, 0] = True  # the pedestrian
    states = np.full((n, 1, 2), CellState.UNKNOWN, dtype=np.int8)
    features = np.column_stack([40.0 - x, tracked_speed, tracked_accel])  # [distance, speed, accel]
    frames = EpisodeFrames(
        "hand_made",
        "g",
        t,
        truth,
        states,
        np.zeros((n, 1, 2), dtype=bool),
        features,
        t >= WINDOW_S - 1e-9,
        np.column_stack([x, np.zeros(n), np.zeros(n)]),
        GridGeometry((0.0, 0.0), 1.0, (1, 2)),
        40.0 - x,
        tracked_speed,
        tracked_accel,
    )
    return episode, frames


def _warm_up_trial() -> tuple[Episode, EpisodeFrames, np.ndarray]:
    """True car: +3 m/s^2 from 0.5 to 1.0 s (inside the tracker's warm-up), +1 m/s^2 from 4 to 5 s.

    The tracker starts 4 m/s too fast and decays to the truth by 1.5 s, with an acceleration
    transient of +9.9 m/s^2 at 0.7 s; after that it follows the truth exactly.
    """
    n = 70
    t = np.arange(n) * DT_S
    true_accel = np.where((t > 0.5) & (t <= 1.0), 3.0, 0.0) + np.where((t > 4.0) & (t <= 5.0), 1.0, 0.0)
    true_speed = 5.0 + np.concatenate([[0.0], np.cumsum(true_accel[1:] * DT_S)])
    warm = t < 1.5
    tracked_speed = true_speed + np.where(warm, 4.0 * (1.5 - t) / 1.5, 0.0)
    tracked_accel = np.concatenate([[0.0], np.diff(true_speed) / DT_S])
    tracked_accel[warm] = np.where(np.isclose(t[warm], 0.7), 9.9, tracked_accel[warm] + 2.0)
    return *_trial(true_speed, tracked_speed, tracked_accel), t


def test_the_warm_up_is_not_settled_and_the_settled_part_is():
    episode, frames, t = _warm_up_trial()
    mask = settled_steps(t, frames.speed_mps, frames.accel_mps2, episode.observed.speed_mps, WINDOW_S)
    # The tracker is off until 1.5 s; a step is settled once its whole 0.5 s window is past that.
    assert not mask[t < 1.5 + WINDOW_S - 1e-9].any()
    assert mask[t >= 2.0 - 1e-9].all()


def test_example_step_skips_the_warm_up_transient():
    episode, frames, t = _warm_up_trial()
    found = example_step(episode, frames, +1.0, WINDOW_S)
    assert found is not None
    score, step = found
    # The strongest true acceleration after the warm-up: +1 m/s^2 between 4 and 5 s.
    assert 4.0 < t[step] <= 5.0 + 1e-9 and score == pytest.approx(1.0)
    # Without the rule (no bounds, no delay) the warm-up would win: the test can tell them apart.
    loose = SettledRule(accel_tolerance_mps2=1e9, speed_tolerance_mps=1e9, min_tracked_s=0.0)
    _, loose_step = example_step(episode, frames, +1.0, WINDOW_S, loose)
    assert t[loose_step] < 1.5


def test_example_step_skips_a_mid_trial_glitch_of_the_tracker():
    n = 60
    t = np.arange(n) * DT_S
    true_accel = np.where((t > 3.0) & (t <= 3.5), 2.0, 0.0) + np.where((t > 4.5) & (t <= 5.0), 0.8, 0.0)
    true_speed = 5.0 + np.concatenate([[0.0], np.cumsum(true_accel[1:] * DT_S)])
    tracked_accel = np.concatenate([[0.0], np.diff(true_speed) / DT_S])
    tracked_accel[(t > 3.0) & (t <= 3.5)] += 1.5  # the tracker overshoots during the strong push
    episode, frames = _trial(true_speed, true_speed.copy(), tracked_accel)
    _, step = example_step(episode, frames, +1.0, WINDOW_S)
    assert 4.5 < t[step] <= 5.0 + 1e-9


def test_no_settled_step_gives_no_example():
    n = 30
    true_speed = np.full(n, 5.0)
    episode, frames = _trial(true_speed, true_speed + 2.0, np.full(n, 1.0))
    assert example_step(episode, frames, +1.0, WINDOW_S) is None


@settings(max_examples=60, deadline=None)
@given(
    bad=st.lists(st.booleans(), min_size=2, max_size=40),
    window_steps=st.integers(0, 6),
    delay_steps=st.integers(0, 8),
)
def test_settled_steps_matches_a_brute_force_window_scan(bad, window_steps, delay_steps):
    bad_arr = np.array(bad)
    n = bad_arr.size
    t = np.arange(n) * DT_S
    true_speed = np.full(n, 5.0)
    tracked_speed = np.where(bad_arr, 6.0, 5.0)  # 1 m/s off where bad: beyond the 0.5 m/s bound
    rule = SettledRule(min_tracked_s=delay_steps * DT_S)
    got = settled_steps(t, tracked_speed, np.zeros(n), true_speed, window_steps * DT_S, rule)
    expected = np.array(
        [k - window_steps >= delay_steps and not bad_arr[max(k - window_steps, 0) : k + 1].any() for k in range(n)]
    )
    np.testing.assert_array_equal(got, expected)


def test_settled_rule_and_inputs_are_checked():
    with pytest.raises(ValueError, match="accel_tolerance_mps2"):
        SettledRule(accel_tolerance_mps2=float("nan"))
    with pytest.raises(ValueError, match="min_tracked_s"):
        SettledRule(min_tracked_s=-1.0)
    with pytest.raises(ValueError, match="shape"):
        settled_steps(np.arange(3.0), np.zeros(3), np.zeros(2), np.zeros(3), 0.5)


# --- Fig. 4: every actionlet has its own tick label ---------------------------------------------


def test_actionlet_labels_are_distinct_where_centroids_round_alike():
    # Distances 10.1-10.45 and 26.0-26.4 all round to "10" and "26"; speeds and accelerations too.
    distances = [10.1, 10.3, 10.45, 10.2, 26.0, 26.2, 26.4, 26.1, 5.0, 5.2, 5.4, 5.1]
    centroids = np.array([[d, *np.full(10, 5.0), *np.full(10, 0.0)] for d in distances])
    labels = actionlet_tick_labels(centroids, 10)
    assert len(labels) == 12 and len(set(labels)) == 12
    assert labels[0].startswith("#1:") and "10 m" in labels[0]


def test_fig4_tick_labels_are_unique():
    import matplotlib.pyplot as plt

    from pasmap.experiments.occupancy.figure_data import fig4_data
    from pasmap.experiments.occupancy.plots import fig4_figure
    from pasmap.imputation import ImputationConfig, PeopleAsSensors
    from pasmap.pipeline import MappingConfig, map_episode
    from pasmap.sim import StudyConfig, simulate_study

    episode = next(e for e in simulate_study(StudyConfig(n_trials=5), seed=0) if e.pedestrians)
    frames = map_episode(episode, MappingConfig())
    rng = np.random.default_rng(1)
    distances = np.repeat([10.1, 10.3, 10.45, 10.2, 26.0, 26.2, 26.4, 26.1, 5.0, 5.2, 5.4, 5.1], 20)
    features = np.column_stack([distances, np.full((distances.size, 10), 5.0), np.zeros((distances.size, 10))])
    features += rng.normal(scale=0.01, size=features.shape)
    truth = rng.random((distances.size, *frames.geometry.shape)) < 0.1
    model = PeopleAsSensors(ImputationConfig(n_actions=12)).fit(features, truth)
    step = int(np.flatnonzero(frames.truth.any(axis=(1, 2)) & frames.valid_step)[0])
    fig = fig4_figure(fig4_data({"driver slows down": (episode, frames, step)}, model))
    try:
        bars = fig.axes[1]
        labels = [t.get_text() for t in bars.get_xticklabels()]
        assert len(labels) == 12 and len(set(labels)) == 12
        assert bars.get_xlim()[1] < 12  # no empty room right of the last bar
    finally:
        plt.close(fig)


# --- fig_lead_time: one panel per method, the operating region not squeezed ---------------------


def _evidence(n_trials: int = 12):
    from pasmap.evaluation.driver_evidence import TrialEvidence

    rng = np.random.default_rng(3)
    trials = []
    for i in range(n_trials):
        n = 20
        hidden = np.zeros(n, dtype=bool)
        seen = np.zeros(n, dtype=bool)
        if i % 2 == 0:  # hidden from step 5, seen by the lidar from step 12
            hidden[5:12] = True
            seen[12:] = True
        scores = {
            m: np.clip(rng.random(n) * 0.5 + (0.4 if i % 2 == 0 else 0.0) * (np.arange(n) >= 5), 0, 1)
            for m in ("a", "b", "c")
        }
        trials.append(TrialEvidence(f"t{i}", "g", np.arange(n) * 0.1, hidden, hidden, seen, scores))
    return trials


def test_lead_time_figure_gives_each_method_its_panel_and_widens_the_low_false_region():
    import matplotlib.pyplot as plt

    from pasmap.experiments.occupancy.figure_data import lead_time_data
    from pasmap.experiments.occupancy.plots import lead_time_figure

    methods = ["a", "b", "c"]
    fig = lead_time_figure(lead_time_data(_evidence(), methods, {m: 0.7 for m in methods}, 0.1), "seed 0")
    try:
        visible = [ax for ax in fig.axes if ax.get_visible()]
        assert len(visible) == 3
        for ax, method in zip(visible, methods, strict=True):
            assert method in ax.get_title()
            # 0.2 false warnings lies at least 40% of the way across (a linear axis: 20%).
            fraction = ax.transAxes.inverted().transform(ax.transData.transform((0.2, 0.0)))[0]
            assert fraction >= 0.4
            # The panel's own method is drawn above the grey context lines of the others.
            coloured = [
                line
                for line in ax.get_lines()
                if line.get_color() != "0.82" and line.get_linestyle() == "-" and len(line.get_xdata()) > 1
            ]
            grey = [line for line in ax.get_lines() if line.get_color() == "0.82"]
            assert (
                len(grey) == 2
                and coloured
                and min(c.get_zorder() for c in coloured) > max(g.get_zorder() for g in grey)
            )
        assert "seed 0" in fig.get_suptitle()
    finally:
        plt.close(fig)


# --- sim_peak_deceleration: the histogram's axis ends with its data ------------------------------


def test_peak_deceleration_histogram_axis_ends_with_its_data(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from pasmap.experiments.sim_figures import plot_peak_deceleration
    from pasmap.sim import StudyConfig, peak_deceleration_mps2, simulate_study

    episodes = simulate_study(StudyConfig(n_trials=40), seed=1)
    peaks = np.array([peak_deceleration_mps2(e.time_s, e.observed.speed_mps) for e in episodes])
    no_ped = np.array([e.labels.get("pedestrian") == "none" for e in episodes])
    assert peaks[~no_ped].max() > 1.5 * peaks[no_ped].max()  # the case where the old axis ran on
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    plot_peak_deceleration(episodes, tmp_path / "p.png")
    histogram = kept[-1].axes[1]
    top = max(peaks[no_ped].max(), 1.2)
    assert top <= histogram.get_xlim()[1] <= top * (1 + 2 / 30) + 1e-9
    monkeypatch.undo()
    plt.close(kept[-1])


def test_dut_examples_skip_the_warm_up():
    from types import SimpleNamespace

    from pasmap.experiments.dut.figure_data import pick_examples

    episode, frames, t = _warm_up_trial()
    steps = np.flatnonzero(frames.valid_step)
    truth = frames.truth[steps].copy()
    truth[t[steps] < 1.5, 0, 1] = True  # two hidden pedestrian cells during the warm-up, one after
    interaction = SimpleNamespace(
        episode=SimpleNamespace(observed=episode.observed, labels={"clip": "c1"}),
        frames=frames,
        steps=steps,
        truth=truth,
        valid=np.ones_like(truth),
        cell_states=frames.cell_states[steps],
    )
    ((k, step),) = pick_examples([interaction], n=1, window_s=WINDOW_S)
    assert k == 0 and t[steps[step]] >= 2.0 - 1e-9
    loose = SettledRule(accel_tolerance_mps2=1e9, speed_tolerance_mps=1e9, min_tracked_s=0.0)
    ((_, loose_step),) = pick_examples([interaction], n=1, window_s=WINDOW_S, rule=loose)
    assert t[steps[loose_step]] < 1.5
