"""The closed loop's per-step shortcuts against the array rules written out, bit for bit.

The planner's few-source path (plain floats) and its array path, the risk cells, the block index
of a grid at heading 0 and the mapper's shifted memory, each against the formula as plain array
expressions (masks, broadcasting, no culling or caching).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import expit

from pasmap.grid import GridGeometry
from pasmap.lidar import CellState
from pasmap.online import MapEstimate
from pasmap.online.resample import block_index
from pasmap.planning import PlannerConfig, SpeedPlanner
from pasmap.planning import speed_planner as sp
from pasmap.planning.risk import risk_sources_from_estimate


def _plan_written_out(sources, radius, pose, speed, config):
    """``s*`` and the limit as array expressions over every source (masks, no pruning order tricks)."""
    x, y, heading = pose
    c, s = math.cos(heading), math.sin(heading)
    fx, fy = x + c * config.ego_length_m / 2, y + s * config.ego_length_m / 2
    dx, dy = sources[:, 0] - fx, sources[:, 1] - fy
    band = config.ego_width_m / 2 + config.pedestrian_radius_m + config.lateral_margin_m
    u, d = c * dx + s * dy, np.maximum(np.abs(-s * dx + c * dy) - band, 0.0)
    r = np.broadcast_to(np.asarray(radius, dtype=float), u.shape)
    b, tr, vp, margin = (
        config.comfort_decel_mps2,
        config.reaction_time_s,
        config.pedestrian_speed_mps,
        config.stop_margin_m,
    )
    reach = vp * (tr + max(speed, 0.0) / b) + r
    ok = (d < reach) & (u >= 0.0)
    s_star = math.inf
    if ok.any():
        half = np.sqrt(reach[ok] * reach[ok] - d[ok] * d[ok])
        start, end = u[ok] - half, u[ok] + half
        ahead = (end >= 0.0) & (start <= config.horizon_m)
        if ahead.any():
            s_star = float(max(start[ahead].min(), 0.0))
    keep = (u >= 0.0) & (u - d <= config.horizon_m)
    u, d, r = u[keep], d[keep], r[keep]
    if not u.size:
        return s_star, math.inf
    v_reach = b * ((d - r) / vp - tr)
    room = np.maximum(u - margin, 0.0)
    upper = np.maximum(v_reach, 2.0 * room / (tr + np.sqrt(tr * tr + 2.0 * room / b)))
    qa, qb = 1.0 / (2.0 * b), tr + vp / b
    qc = -(u - margin - vp * tr - r)
    root = np.where(qc < 0, (-qb + np.sqrt(qb * qb - 4.0 * qa * np.minimum(qc, 0.0))) / (2.0 * qa), 0.0)
    lower = np.maximum(v_reach, root)
    binding = lower <= upper.min()
    u, d, r, v_reach, lower = u[binding], d[binding], r[binding], v_reach[binding], lower[binding]
    best = math.inf
    for i in np.argsort(lower, kind="stable"):  # lowest bound first, stopping past the best limit
        if min(lower[i], sp._SPEED_CAP_MPS) - sp._PRUNE_TOL_MPS > best:
            break
        best = min(best, sp._bisect_one(float(u[i]), float(d[i]), float(r[i]), float(v_reach[i]), b, tr, vp, margin))
    return s_star, best


@pytest.mark.parametrize("n_sources", [1, 3, 12, 40, 41, 90])
def test_planner_paths_equal_the_rule_written_out(n_sources):
    rng = np.random.default_rng(n_sources)
    planner = SpeedPlanner(PlannerConfig())
    finite = 0
    for _ in range(150):
        heading = 0.0 if rng.random() < 0.6 else float(rng.uniform(-np.pi, np.pi))
        pose = (float(rng.uniform(-50, 50)), float(rng.uniform(-5, 5)), heading)
        along = rng.uniform(-10.0, 45.0, n_sources)
        side = rng.uniform(-8.0, 8.0, n_sources)
        c, s = math.cos(heading), math.sin(heading)
        sources = np.column_stack([pose[0] + c * along - s * side, pose[1] + s * along + c * side])
        radius = 0.5 if rng.random() < 0.5 else rng.choice([0.5, 0.4], n_sources)
        speed = float(rng.uniform(0.0, 15.0))
        plan = planner.plan_sources(sources, radius, pose, speed, 10.0)
        want = _plan_written_out(sources, radius, pose, speed, planner.config)
        assert (plan.conflict_distance_m, plan.safe_speed_mps) == want
        finite += math.isfinite(plan.safe_speed_mps)
    assert finite > 20


def _estimate(rng, shape=(40, 50), res=1.0):
    origin = (float(rng.integers(-100, 100)) * res, float(rng.integers(-100, 100)) * res)
    geometry = GridGeometry(origin, res, shape)
    log_odds = rng.normal(0.0, 2.0, shape)
    log_odds[rng.random(shape) < 0.05] = 0.0  # probability 0.5 exactly
    states = rng.choice(np.array([CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN], dtype=np.int8), shape)
    pose = (origin[0] + shape[1] * res / 2, origin[1] + shape[0] * res / 2, 0.0)
    return MapEstimate(0.0, geometry, log_odds, log_odds, states, (), pose)


def _risk_written_out(estimate, rule, tau, vehicles, margin, window):
    geometry = estimate.geometry
    res = geometry.resolution_m
    (x0, y0), (n_rows, n_cols) = geometry.origin_xy_m, geometry.shape
    row0 = col0 = 0
    rows_, cols_ = slice(None), slice(None)
    if window is not None:
        wx0, wx1, wy0, wy1 = window
        col0 = min(max(int(np.floor((wx0 - x0) / res)), 0), n_cols)
        row0 = min(max(int(np.floor((wy0 - y0) / res)), 0), n_rows)
        cols_ = slice(col0, min(max(int(np.ceil((wx1 - x0) / res)), 0), n_cols))
        rows_ = slice(row0, min(max(int(np.ceil((wy1 - y0) / res)), 0), n_rows))
    hidden = estimate.cell_states[rows_, cols_] == CellState.UNKNOWN
    p = {"map": expit(estimate.log_odds[rows_, cols_]), "phantom": 0.5, "free": 0.0}[rule]
    rows, cols = np.nonzero(np.where(hidden, p, 0.0) >= tau)
    xy = np.column_stack([x0 + (cols + col0 + 0.5) * res, y0 + (rows + row0 + 0.5) * res]).reshape(-1, 2)
    inside = np.zeros(xy.shape[0], dtype=bool)
    for x, y, heading, length, width in vehicles:
        c, s = np.cos(heading), np.sin(heading)
        dx, dy = xy[:, 0] - x, xy[:, 1] - y
        along, across = c * dx + s * dy, -s * dx + c * dy
        inside |= (np.abs(along) <= length / 2 + margin) & (np.abs(across) <= width / 2 + margin)
    return xy[~inside]


@pytest.mark.parametrize("res", [1.0, 0.5])
def test_risk_cells_equal_the_rule_written_out(res):
    rng = np.random.default_rng(int(res * 10))
    kinds = set()
    for _ in range(60):
        estimate = _estimate(rng, res=res)
        (x0, y0), (rows, cols) = estimate.geometry.origin_xy_m, estimate.geometry.shape
        ex, ey = estimate.ego_pose[:2]
        vehicles = [
            (float(ex + rng.uniform(-10, 10)), float(ey + rng.uniform(-5, 5)), 0.0, 4.5, 1.8)
            for _ in range(int(rng.integers(0, 3)))
        ]
        if rng.random() < 0.3:  # on the cell lattice: centres exactly on the grown footprint's edges
            vehicles = [(math.floor(ex) + float(rng.integers(-5, 5)), float(math.floor(ey)), 0.0, 6.0, 2.0)]
        if rng.random() < 0.2:
            vehicles.append((float(ex), float(ey), float(rng.uniform(-1, 1)), 4.5, 1.8))
        window = None
        if rng.random() < 0.7:
            wx0, wy0 = x0 + rng.uniform(-5, cols * res), y0 + rng.uniform(-5, rows * res)
            window = (wx0, wx0 + rng.uniform(1, 30), wy0, wy0 + rng.uniform(1, 20))
        for rule, tau in (("map", 0.2), ("map", 0.5), ("map", 0.0), ("phantom", 0.5)):
            got = risk_sources_from_estimate(estimate, rule, tau, vehicles, 0.5, window)
            want = _risk_written_out(estimate, rule, tau, vehicles, 0.5, window)
            np.testing.assert_array_equal(got, want)
            assert got.shape == want.shape
            kinds.add((len(vehicles) == 1, got.shape[0] > 0))
    assert {(True, True), (False, True)} <= kinds


@pytest.mark.parametrize("heading", [0.0, -0.0])
def test_block_index_at_heading_zero_equals_the_two_dimensional_sums(heading):
    rng = np.random.default_rng(8)
    source = GridGeometry((2.25, -10.0), 1.0, (20, 30))
    covered = 0
    for _ in range(200):
        res = float(rng.choice([1.0, 0.5]))
        world = GridGeometry((float(rng.integers(-60, 60)) * res, float(rng.integers(-60, 60)) * res), res, (80, 80))
        pose = (
            world.origin_xy_m[0] + float(rng.uniform(-40, 100)) * res,
            world.origin_xy_m[1] + float(rng.uniform(-40, 100)) * res,
            heading,
        )
        found = block_index(source, pose, world)
        if found is None:
            continue
        (rows, cols), flat, inside = found
        # The general form: both terms of each coordinate summed on the 2-D block.
        c, s = math.cos(heading), math.sin(heading)
        ex = world.origin_xy_m[0] + (np.arange(cols.start, cols.stop) + 0.5) * res - pose[0]
        ey = world.origin_xy_m[1] + (np.arange(rows.start, rows.stop) + 0.5) * res - pose[1]
        col = ((c * ex - 2.25) * 1.0)[None, :] + (s * ey * 1.0)[:, None]
        row = (-s * ex * 1.0)[None, :] + ((c * ey + 10.0) * 1.0)[:, None]
        want_inside = (col >= 0) & (col < 30) & (row >= 0) & (row < 20)
        np.testing.assert_array_equal(inside, want_inside)
        np.testing.assert_array_equal(flat, row.astype(np.intp) * 30 + col.astype(np.intp))
        covered += int(want_inside.any())
    assert covered > 50


def test_shifted_memory_less_the_prior_equals_the_pasted_grid_less_the_prior():
    from pasmap.experiments.driving.policies import mapper_config_for
    from pasmap.online.mapper import OcclusionMapper
    from pasmap.pipeline import MappingConfig

    class _Fitted:  # only what the constructor reads
        grid_shape_ = (20, 30)

        class config:  # noqa: N801 - the attribute the mapper reads
            feature_set = "all"

        @staticmethod
        def prior_log_odds(states, ism):
            return np.zeros(states.shape)

    mapper = OcclusionMapper(_Fitted(), mapper_config_for(MappingConfig()))  # type: ignore[arg-type]
    rng = np.random.default_rng(3)
    n, l0 = mapper._n, mapper._l0
    assert np.array_equal(mapper._shifted_excess((0, 0)), np.zeros((n, n)))
    for _ in range(50):
        mapper._log_odds = rng.normal(0.0, 1.5, (n, n))
        mapper._origin_ij = (int(rng.integers(-50, 50)), int(rng.integers(-50, 50)))
        shift = rng.integers(-3, 4, 2) if rng.random() < 0.9 else rng.integers(-90, 90, 2)
        origin_ij = (mapper._origin_ij[0] + int(shift[0]), mapper._origin_ij[1] + int(shift[1]))
        pasted = np.full((n, n), l0)
        for i in range(n):
            for j in range(n):
                si, sj = i + origin_ij[1] - mapper._origin_ij[1], j + origin_ij[0] - mapper._origin_ij[0]
                if 0 <= si < n and 0 <= sj < n:
                    pasted[i, j] = mapper._log_odds[si, sj]
        got = mapper._shifted_excess(origin_ij)
        assert got.tobytes() == (pasted - l0).tobytes()  # zeros included, sign and all
