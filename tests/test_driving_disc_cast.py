"""The closed loop's culled cast at the pedestrian against the full ray cast, bit for bit."""

from __future__ import annotations

import numpy as np

from pasmap.raycast import first_hit_distances
from pasmap.sim.closed_loop import _disc_beam_distances

ANGLES = -np.pi + 2 * np.pi / 1440 * np.arange(1440)
COS_A, SIN_A = np.cos(ANGLES), np.sin(ANGLES)


def _culled_sweep(origin, discs, px, py, r):
    """Every beam's distance from the culled cast: the beams it casts, inf elsewhere."""
    beams, near = _disc_beam_distances(origin, COS_A, SIN_A, discs, px, py, r)
    if beams is None:
        return near
    out = np.full(COS_A.size, np.inf)
    out[beams] = near
    return out


def test_culled_disc_cast_equals_the_full_cast():
    rng = np.random.default_rng(4)
    hits = 0
    for _ in range(300):
        origin = rng.uniform(-50.0, 50.0, 2)
        # Mostly far (the culled branch), some within 2 r (every beam cast), one in ten inside.
        px, py = origin + rng.normal(0.0, 20.0, 2) * (0.02 if rng.random() < 0.1 else 1.0)
        r = float(rng.uniform(0.2, 0.5))
        discs = np.array([[px, py, r]])
        full = first_hit_distances(origin, COS_A, SIN_A, np.zeros((0, 2, 2)), discs)
        np.testing.assert_array_equal(_culled_sweep(origin, discs, float(px), float(py), r), full)
        hits += int(np.isfinite(full).any())
    assert hits > 250


def test_disc_cast_on_nearby_beams_equals_the_full_sweep():
    """Casting only the beams near a disc's bearing gives the full sweep's distances, bit for bit,
    also where the disc straddles the sweep's seam at -pi and when the origin is next to it."""
    rng = np.random.default_rng(4)
    origin = np.array([3.0, -1.0])
    cases = [(origin[0] - 7.0, origin[1] + 1e-9), (origin[0] - 7.0, origin[1] - 1e-9), (origin[0] + 0.5, origin[1])]
    cases += [tuple(origin + rng.uniform(-40.0, 40.0, size=2)) for _ in range(200)]
    for px, py in cases:
        r = float(rng.uniform(0.2, 0.6))
        discs = np.array([[px, py, r]])
        full = first_hit_distances(origin, COS_A, SIN_A, np.zeros((0, 2, 2)), discs)
        np.testing.assert_array_equal(_culled_sweep(origin, discs, px, py, r), full)
        assert np.isfinite(full).any()
