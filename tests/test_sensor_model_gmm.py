"""Soft actionlets: proper densities, and the hard limit equals the counted table."""

from __future__ import annotations

import numpy as np

from pasmap.sensor_models import EmpiricalCellModel, GaussianActionletModel


def test_likelihoods_integrate_to_one_over_behaviour():
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal(-2, 0.5, 400), rng.normal(1.5, 1.0, 600)])[:, None]
    occ = np.column_stack([x[:, 0] < 0, rng.random(1000) < 0.3])
    model = GaussianActionletModel(n_components=3, random_state=0).fit(x, occ)
    grid = np.linspace(-12, 12, 24001)[:, None]
    dens = np.exp(model.log_likelihood(grid))  # (2, n, cells)
    integral = dens.sum(axis=1) * (grid[1, 0] - grid[0, 0])
    np.testing.assert_allclose(integral, 1.0, atol=1e-4)
    # The ratio is the ratio of those densities.
    np.testing.assert_allclose(
        model.log_likelihood_ratio(grid[::1000]),
        model.log_likelihood(grid[::1000])[1] - model.log_likelihood(grid[::1000])[0],
        atol=1e-9,
    )
    np.testing.assert_allclose(np.exp(model.log_mixing_).sum(axis=2), 1.0)


def test_well_separated_components_reduce_to_the_counted_table():
    rng = np.random.default_rng(2)
    centres = np.array([-20.0, 0.0, 20.0])
    labels = rng.integers(0, 3, 900)
    x = (centres[labels] + rng.normal(0, 0.3, 900))[:, None]
    occ = np.column_stack([labels == 0, (labels == 1) & (rng.random(900) < 0.5)])
    gmm = GaussianActionletModel(n_components=3, random_state=0).fit(x, occ)
    order = np.argsort(gmm.means_[:, 0])
    hard = np.argsort(order)[gmm.responsibilities(x).argmax(axis=1)]
    table = EmpiricalCellModel(alpha=1.0).fit(occ, hard, 3)
    probe = centres[:, None]
    np.testing.assert_allclose(gmm.log_likelihood_ratio(probe), table.log_likelihood_ratio(np.arange(3)), atol=1e-6)
