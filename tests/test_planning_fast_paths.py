"""The planner's bisection in plain floats against the rule written out with max(), bit for bit."""

from __future__ import annotations

import math

import numpy as np

from pasmap.planning import speed_planner
from pasmap.planning.speed_planner import _bisect_one


def _with_max(u, d, r_src, v_reach, b, tr, vp, margin):
    cap, n = speed_planner._SPEED_CAP_MPS, speed_planner._BISECTIONS

    def holds(v):
        reach = vp * (tr + v / b) + r_src
        return max(u - math.sqrt(max(reach * reach - d * d, 0.0)), 0.0) - margin - (v * v / (2 * b) + v * tr) >= 0.0

    if v_reach >= cap:
        return cap
    lo = max(v_reach, 0.0)
    if not holds(lo):
        return lo
    a, hi = lo, cap
    for _ in range(n):
        mid = 0.5 * (a + hi)
        if holds(mid):
            a = mid
        else:
            hi = mid
    return a


def test_bisection_equals_the_rule_written_out_with_max():
    rng = np.random.default_rng(3)
    kinds = set()
    for _ in range(3000):
        u, d = float(rng.uniform(-5.0, 80.0)), float(rng.uniform(0.0, 10.0))
        r_src, v_reach = float(rng.uniform(0.0, 1.0)), float(rng.uniform(-20.0, 1.2 * speed_planner._SPEED_CAP_MPS))
        b, tr, vp, margin = float(rng.uniform(1, 8)), float(rng.uniform(0, 2)), float(rng.uniform(0.5, 3)), 2.0
        got = _bisect_one(u, d, r_src, v_reach, b, tr, vp, margin)
        want = _with_max(u, d, r_src, v_reach, b, tr, vp, margin)
        assert got == want or (math.isnan(got) and math.isnan(want))
        kinds.add("cap" if got == speed_planner._SPEED_CAP_MPS else "reach" if got == max(v_reach, 0.0) else "bisected")
    assert kinds == {"cap", "reach", "bisected"}
