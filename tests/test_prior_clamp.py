"""The prior clamp chosen by held-out log-loss, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.imputation import (
    ImputationConfig,
    PeopleAsSensors,
)
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.selection import tune_by_grouped_cv, tune_prior_clamp


def _data(rng: np.random.Generator, n: int, rate: float):
    features = rng.normal(size=(n, 3))
    truth = np.zeros((n, 2, 2), dtype=bool)
    truth[:, 0, 0] = rng.random(n) < rate
    states = np.full((n, 2, 2), CellState.UNKNOWN, dtype=np.int8)
    return features, truth, states


def test_clamp_below_the_base_rate_wins_with_the_closed_form_log_loss() -> None:
    rng = np.random.default_rng(0)
    x, y, s = _data(rng, 4000, 0.02)
    # One actionlet: no driver evidence (llr = 0), the posterior of a hidden cell is its clamped rate.
    config = ImputationConfig(n_actions=1, fuse_cells="hidden", hidden_prior="base_rate", base_rate_alpha=1e-9)
    model = PeopleAsSensors(config).fit(x, y, cell_states=s)
    rate = model.hidden_rate_.reshape(2, 2)
    xv, yv, sv = _data(rng, 4000, 0.02)
    low, loss = tune_prior_clamp(model, [xv], [yv], [sv], None, InverseSensorModel(), (1e-3, 0.01, 0.12))
    # Cell (0, 0) has rate 0.02 (no bound binds below it); the other cells are never occupied.
    assert low == 1e-3
    for bound in (1e-3, 0.01, 0.12):
        p = np.clip(rate, bound, 0.97)
        expected = -np.mean(np.where(yv, np.log(p), np.log1p(-p)))
        assert loss[bound] == pytest.approx(expected, rel=1e-9)
    assert loss[0.12] > loss[0.01] > loss[1e-3]


def test_grouped_cv_picks_a_low_clamp_and_keeps_old_results_without_candidates() -> None:
    rng = np.random.default_rng(1)
    episodes = [_data(rng, 200, 0.01) for _ in range(6)]
    args = (
        [e[0] for e in episodes],
        [e[1] for e in episodes],
        [e[2] for e in episodes],
        [np.ones_like(e[1]) for e in episodes],
        [f"g{i}" for i in range(6)],
    )
    config = ImputationConfig(n_actions=2, fuse_cells="hidden", hidden_prior="base_rate")
    plain = tune_by_grouped_cv(*args, config, InverseSensorModel(), n_folds=3)
    assert plain.prior_clamp_low is None and plain.log_loss_by_clamp == {}
    tuned = tune_by_grouped_cv(*args, config, InverseSensorModel(), n_folds=3, prior_clamps=(1e-3, 0.12))
    assert tuned.prior_clamp_low == 1e-3
    assert tuned.log_loss_by_clamp[1e-3] < tuned.log_loss_by_clamp[0.12]
