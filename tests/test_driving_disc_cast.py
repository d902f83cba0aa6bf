"""The closed loop's culled cast at the pedestrian against the full ray cast, bit for bit."""

from __future__ import annotations

import numpy as np

from pasmap.raycast import first_hit_distances
from pasmap.sim.closed_loop import _disc_distances


def test_culled_disc_cast_equals_the_full_cast():
    rng = np.random.default_rng(4)
    angles = -np.pi + 2 * np.pi / 1440 * np.arange(1440)
    cos_a, sin_a = np.cos(angles), np.sin(angles)
    hits = 0
    for _ in range(300):
        origin = rng.uniform(-50.0, 50.0, 2)
        # Mostly far (the culled branch), some within 2 r (every beam cast), one in ten inside.
        px, py = origin + rng.normal(0.0, 20.0, 2) * (0.02 if rng.random() < 0.1 else 1.0)
        r = float(rng.uniform(0.2, 0.5))
        discs = np.array([[px, py, r]])
        full = first_hit_distances(origin, cos_a, sin_a, np.zeros((0, 2, 2)), discs)
        got = _disc_distances(origin, cos_a, sin_a, discs, float(px), float(py), r)
        np.testing.assert_array_equal(got, full)
        hits += int(np.isfinite(full).any())
    assert hits > 250
