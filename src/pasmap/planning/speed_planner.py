"""The speed planner: the stopping-distance rule over risk cells, else IDM.

For a risk source at ``(u, l)`` in the ego's path frame (``u`` ahead of the front bumper, ``l``
to the side), a pedestrian walking at up to ``v_p`` reaches the ego's path (its body, grown by
the pedestrian's radius and a margin) within the time the ego needs to stop,
``T = t_r + v / b``, at every path point within ``R = v_p T + r_source`` of the source: from
``u - sqrt(R^2 - d^2)`` on, where ``d`` is the source's lateral distance outside that band. The
first such point ahead, ``s*``, less a stop margin, is the distance the ego must be able to stop
in: ``v^2 / (2 b) + v t_r <= s* - margin``. Since the reach grows with the speed, the speed limit
is the highest speed at which the rule holds for every source (:func:`admissible_speed_mps`;
with the reach frozen it is :func:`pasmap.planning.safe_speed_mps` of ``s* - margin``). The command is IDM's free-road acceleration
towards the desired speed, or less: the speed is brought to the limit with a time constant short
enough (a quarter of ``t_r`` at most) that the approach to a stop point cannot overshoot it,
but never braking harder than a stop within the room left needs (``v^2 / (2 (s* - margin))``:
a limit that drops, as a risk cell appears, uses up the reaction-time buffer instead of
slamming the brakes), and never harder than ``max_brake_mps2``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.online import MapEstimate
from pasmap.planning.config import PlannerConfig
from pasmap.planning.kinematics import idm_free_acceleration_mps2
from pasmap.planning.risk import VehicleBox, risk_sources_from_estimate

__all__ = ["SpeedPlan", "SpeedPlanner", "admissible_speed_mps", "first_conflict_distance_m"]

#: Upper end of the speed search [m/s] (no street speed comes near it).
_SPEED_CAP_MPS = 40.0
_BISECTIONS = 30
#: Margin [m/s] by which a source's lower bound must exceed the smallest limit found to skip it
#: (the bisection's resolution is _SPEED_CAP_MPS / 2**_BISECTIONS, about 4e-8 m/s).
_PRUNE_TOL_MPS = 1e-6
#: Up to this many sources the planner works source by source in plain floats (:func:`_few_sources`).
_FEW_SOURCES = 40


@dataclass(frozen=True)
class SpeedPlan:
    """One step's plan.

    Attributes
    ----------
    accel_mps2 : float
        Commanded acceleration [m/s^2].
    conflict_distance_m : float
        ``s*``: distance from the front bumper to the first path point a pedestrian could reach
        before the ego stops (inf: none within the horizon) [m].
    safe_speed_mps : float
        The rule's speed limit (inf without a conflict) [m/s].
    n_sources : int
        Risk cells (or sources) considered.
    """

    accel_mps2: float
    conflict_distance_m: float
    safe_speed_mps: float
    n_sources: int


def first_conflict_distance_m(
    sources_xy_m: NDArray[np.float64],
    source_radius_m: float | NDArray[np.float64],
    ego_pose: tuple[float, float, float],
    speed_mps: float,
    config: PlannerConfig,
) -> float:
    """``s*``: the first path point ahead of the front bumper that a pedestrian could reach [m].

    Parameters
    ----------
    sources_xy_m : ndarray of shape (n, 2)
        Where a pedestrian may stand [m] (risk-cell centres, or true pedestrians).
    source_radius_m : float or ndarray of shape (n,)
        How far from its centre a source reaches already [m]: half a cell for a risk cell (a
        pedestrian's centre may lie anywhere in it), the position uncertainty of a detection,
        0 for a true pedestrian.
    ego_pose : (x_m, y_m, heading_rad)
        Ego centre and heading; the path runs straight along the heading.
    speed_mps : float
    config : PlannerConfig

    Returns
    -------
    float
        Distance [m], 0 when a pedestrian could already reach the path at the bumper, inf when no
        source reaches the path within ``config.horizon_m``. Sources the bumper has passed do not
        count (see :func:`admissible_speed_mps`).
    """
    if sources_xy_m.shape[0] == 0:
        return math.inf
    return _first_conflict(*_path_frame(sources_xy_m, ego_pose, config), source_radius_m, speed_mps, config)


def _first_conflict(
    u: NDArray[np.float64],
    d: NDArray[np.float64],
    source_radius_m: float | NDArray[np.float64],
    speed_mps: float,
    config: PlannerConfig,
) -> float:
    """:func:`first_conflict_distance_m` of sources already in the path frame (:func:`_path_frame`)."""
    stop_time = config.reaction_time_s + max(speed_mps, 0.0) / config.comfort_decel_mps2
    reach = config.pedestrian_speed_mps * stop_time + source_radius_m
    ok = np.flatnonzero((d < reach) & (u >= 0.0))
    if not ok.size:
        return math.inf
    d_ok = d.take(ok)
    reach_sq: float | NDArray[np.float64]
    if isinstance(reach, float):  # one radius for all: the same products, as a scalar
        reach_sq = reach * reach
    else:
        reach_ok = np.broadcast_to(reach, d.shape).take(ok)
        reach_sq = reach_ok * reach_ok
    half_chord = np.sqrt(reach_sq - d_ok * d_ok)
    u_ok = u.take(ok)
    start, end = u_ok - half_chord, u_ok + half_chord
    # Points behind the front bumper are passed already; a reach that covers the bumper is 0.
    ahead = (end >= 0.0) & (start <= config.horizon_m)
    if not ahead.any():
        return math.inf
    return float(max(start[ahead].min(), 0.0))


def _path_frame(
    sources_xy_m: NDArray[np.float64], ego_pose: tuple[float, float, float], config: PlannerConfig
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sources in the path frame: ``u`` ahead of the front bumper, ``d`` outside the body band [m]."""
    x, y, heading = ego_pose
    c, s = math.cos(heading), math.sin(heading)
    fx, fy = x + c * config.ego_length_m / 2, y + s * config.ego_length_m / 2
    dx = sources_xy_m[:, 0] - fx
    dy = sources_xy_m[:, 1] - fy
    band = config.ego_width_m / 2 + config.pedestrian_radius_m + config.lateral_margin_m
    return c * dx + s * dy, np.maximum(np.abs(-s * dx + c * dy) - band, 0.0)


def admissible_speed_mps(
    sources_xy_m: NDArray[np.float64],
    source_radius_m: float | NDArray[np.float64],
    ego_pose: tuple[float, float, float],
    config: PlannerConfig,
) -> float:
    """The rule's speed limit: the highest speed that keeps the stopping-distance rule for every source [m/s].

    At speed ``v`` a source reaches the path within the stopping time when ``R(v) = v_p (t_r +
    v / b) + r_source`` exceeds its distance to the path ahead; then the ego must stop, from
    ``v``, before the first point reached, ``s*(v) = max(u - sqrt(R^2 - d^2), 0)``, less the
    stop margin: ``v^2 / (2 b) + v t_r <= s*(v) - margin``. Below the reach speed a source does
    not constrain; above it the condition gets harder as ``v`` grows, so the limit per source is
    the larger of the two ends, found by bisection, and the limit is the smallest over sources
    (inf without sources). Sources beyond the horizon, and sources the front bumper has passed
    (braking cannot help against those), are ignored.
    """
    if sources_xy_m.shape[0] == 0:
        return math.inf
    return _admissible(*_path_frame(sources_xy_m, ego_pose, config), source_radius_m, config)


def _admissible(
    u: NDArray[np.float64], d: NDArray[np.float64], source_radius_m: float | NDArray[np.float64], config: PlannerConfig
) -> float:
    """:func:`admissible_speed_mps` of sources already in the path frame (:func:`_path_frame`)."""
    # A source the front bumper has passed is beside or behind the ego: braking cannot keep it
    # from walking into the ego's side (it only keeps the ego there longer), so it is not one.
    n_all = u.shape
    keep = np.flatnonzero((u >= 0.0) & (u - d <= config.horizon_m))
    if not keep.size:
        return math.inf
    u, d = u.take(keep), d.take(keep)
    r_src: float | NDArray[np.float64]
    if isinstance(source_radius_m, float):  # one radius for all: the same arithmetic, as a scalar
        r_src = float(source_radius_m)
    else:
        r_src = np.broadcast_to(np.asarray(source_radius_m, dtype=float), n_all).take(keep)
    b, tr, vp, margin = (
        config.comfort_decel_mps2,
        config.reaction_time_s,
        config.pedestrian_speed_mps,
        config.stop_margin_m,
    )
    rho = d
    v_reach = b * ((rho - r_src) / vp - tr)  # below it the source cannot reach the path in time

    # Bounds per source in closed form, so that only sources that can be the binding one are
    # bisected: s* <= u gives an upper bound, s* >= u - R(v) (the chord at most R) a lower one,
    # the root of u - m - v_p (t_r + v / b) - r = v^2 / (2 b) + v t_r.
    room = np.maximum(u - margin, 0.0)
    upper = np.maximum(v_reach, 2.0 * room / (tr + np.sqrt(tr * tr + 2.0 * room / b)))  # safe_speed_mps
    qa, qb = 1.0 / (2.0 * b), tr + vp / b
    qc = -(u - margin - vp * tr - r_src)
    root = np.where(qc < 0, (-qb + np.sqrt(qb * qb - 4.0 * qa * np.minimum(qc, 0.0))) / (2.0 * qa), 0.0)
    lower = np.maximum(v_reach, root)
    binding = np.flatnonzero(lower <= upper.min())
    # Each source's limit is bisected on its own, so the smallest can be found lowest bound
    # first: a source's bisected limit is at least its lower bound (capped at the search's
    # upper end) less the bisection's resolution, so once that bound exceeds the smallest limit
    # so far by more than _PRUNE_TOL_MPS, neither it nor any later source can change the minimum.
    # (The binding sources by lower bound, ties in source order.)
    order = binding[np.argsort(lower.take(binding), kind="stable")].tolist()
    us, ds, vs, lows = u.tolist(), d.tolist(), v_reach.tolist(), lower.tolist()
    rs = None if isinstance(r_src, float) else r_src.tolist()
    best = math.inf
    for i in order:
        if min(lows[i], _SPEED_CAP_MPS) - _PRUNE_TOL_MPS > best:
            break
        ri = r_src if rs is None else rs[i]
        best = min(best, _bisect_one(us[i], ds[i], ri, vs[i], b, tr, vp, margin))  # type: ignore[arg-type]
    return best


def _few_sources(
    sources_xy_m: NDArray[np.float64],
    source_radius_m: float | NDArray[np.float64],
    ego_pose: tuple[float, float, float],
    speed_mps: float,
    config: PlannerConfig,
) -> tuple[float, float]:
    """``s*`` and the speed limit of a few sources, source by source in plain floats.

    The arithmetic of :func:`_path_frame`, :func:`_first_conflict` and :func:`_admissible`,
    operation for operation (the config's rates and times are positive, so no division is by
    zero and no square root is of a negative number); for a handful of sources it spares the
    array calls.
    """
    x, y, heading = ego_pose
    c, s = math.cos(heading), math.sin(heading)
    fx, fy = x + c * config.ego_length_m / 2, y + s * config.ego_length_m / 2
    band = config.ego_width_m / 2 + config.pedestrian_radius_m + config.lateral_margin_m
    n = sources_xy_m.shape[0]
    if isinstance(source_radius_m, float):
        radii = [float(source_radius_m)] * n
    else:
        radii = np.broadcast_to(np.asarray(source_radius_m, dtype=float), (n,)).tolist()
    b, tr, vp, margin = (
        config.comfort_decel_mps2,
        config.reaction_time_s,
        config.pedestrian_speed_mps,
        config.stop_margin_m,
    )
    horizon = config.horizon_m
    stop_time = tr + max(speed_mps, 0.0) / b
    reach_speed = vp * stop_time
    sqrt = math.sqrt
    qa, qb = 1.0 / (2.0 * b), tr + vp / b
    two_qa, four_qa, qb2, vp_tr = 2.0 * qa, 4.0 * qa, qb * qb, vp * tr
    s_star = math.inf
    kept: list[tuple[float, float, float, float, float]] = []  # u, d, r, v_reach, lower
    upper_min = math.inf
    for (sx, sy), r in zip(sources_xy_m.tolist(), radii, strict=True):
        dx, dy = sx - fx, sy - fy
        u = c * dx + s * dy
        d = max(abs(-s * dx + c * dy) - band, 0.0)
        # _first_conflict
        reach = reach_speed + r
        if d < reach and u >= 0.0:
            half_chord = sqrt(reach * reach - d * d)
            start = u - half_chord
            if u + half_chord >= 0.0 and start <= horizon and start < s_star:
                s_star = start
        # _admissible's closed-form bounds
        if not (u >= 0.0 and u - d <= horizon):
            continue
        v_reach = b * ((d - r) / vp - tr)
        room = max(u - margin, 0.0)
        upper = max(v_reach, 2.0 * room / (tr + sqrt(tr * tr + 2.0 * room / b)))
        if upper != upper:  # a NaN bound makes the minimum NaN, as numpy's min
            upper_min = math.nan
        elif upper < upper_min:
            upper_min = upper
        qc = -(u - margin - vp_tr - r)
        root = (-qb + sqrt(qb2 - four_qa * qc)) / two_qa if qc < 0 else 0.0
        kept.append((u, d, r, v_reach, max(v_reach, root)))
    if s_star != math.inf:
        s_star = max(s_star, 0.0)
    best = math.inf
    for u, d, r, v_reach, lower in sorted((k for k in kept if k[4] <= upper_min), key=lambda k: k[4]):
        if min(lower, _SPEED_CAP_MPS) - _PRUNE_TOL_MPS > best:
            break
        best = min(best, _bisect_one(u, d, r, v_reach, b, tr, vp, margin))
    return s_star, best


def _bisect_one(
    u: float, d: float, r_src: float, v_reach: float, b: float, tr: float, vp: float, margin: float
) -> float:
    """One source's speed limit: the bisection of :func:`admissible_speed_mps` in plain floats.

    Starts at the reach speed (the limit itself when the rule fails there already) and halves
    ``[lo, _SPEED_CAP_MPS]`` ``_BISECTIONS`` times, keeping the largest speed that holds.
    """
    b2, dd = 2 * b, d * d
    sqrt = math.sqrt
    if v_reach >= _SPEED_CAP_MPS:
        return _SPEED_CAP_MPS
    lo = max(v_reach, 0.0)
    # The rule at v: max(u - chord(v), 0) - margin - (v^2 / (2 b) + v t_r) >= 0, written out
    # (here and in the loop) to spare a call per step.
    # max(x, 0.0) is written ``0.0 if x < 0.0 else x`` (the same value, -0.0 and NaN included).
    reach = vp * (tr + lo / b) + r_src
    sq = reach * reach - dd
    room = u - sqrt(0.0 if sq < 0.0 else sq)
    if not (0.0 if room < 0.0 else room) - margin - (lo * lo / b2 + lo * tr) >= 0.0:
        return lo
    a, hi = lo, _SPEED_CAP_MPS
    for _ in range(_BISECTIONS):
        mid = 0.5 * (a + hi)
        reach = vp * (tr + mid / b) + r_src
        sq = reach * reach - dd
        room = u - sqrt(0.0 if sq < 0.0 else sq)
        if (0.0 if room < 0.0 else room) - margin - (mid * mid / b2 + mid * tr) >= 0.0:
            a = mid
        else:
            hi = mid
    return a


class SpeedPlanner:
    """The stopping-distance rule with risk threshold tau, else IDM (see the module docstring).

    Parameters
    ----------
    config : PlannerConfig, optional
    """

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()

    def corridor_xy_m(
        self, ego_pose: tuple[float, float, float], speed_mps: float
    ) -> tuple[float, float, float, float]:
        """World box (x_min, x_max, y_min, y_max) holding every source that could matter now [m].

        Sources farther from the path than the reach, or beyond the horizon plus the reach,
        cannot give a conflict point (see :func:`first_conflict_distance_m`).
        """
        cfg = self.config
        reach = cfg.pedestrian_speed_mps * (cfg.reaction_time_s + max(speed_mps, 0.0) / cfg.comfort_decel_mps2) + 1.0
        half = cfg.ego_width_m / 2 + cfg.pedestrian_radius_m + cfg.lateral_margin_m + reach
        back, ahead = cfg.ego_length_m / 2 + reach, cfg.ego_length_m / 2 + cfg.horizon_m + reach
        x, y, heading = ego_pose
        c, s = math.cos(heading), math.sin(heading)
        corners = [(x + c * u - s * v, y + s * u + c * v) for u in (-back, ahead) for v in (-half, half)]
        xs, ys = [p[0] for p in corners], [p[1] for p in corners]
        return min(xs), max(xs), min(ys), max(ys)

    def command(
        self, limit_mps: float, conflict_distance_m: float, speed_mps: float, desired_speed_mps: float
    ) -> float:
        """Acceleration [m/s^2] for a speed limit and the current ``s*``."""
        cfg = self.config
        free = idm_free_acceleration_mps2(speed_mps, desired_speed_mps, cfg.idm_max_accel_mps2, cfg.idm_exponent)
        if math.isinf(limit_mps):
            return max(free, -cfg.max_brake_mps2)
        toward_limit = (limit_mps - speed_mps) / cfg.speed_time_constant_s
        if toward_limit < 0.0 and speed_mps > 0.0:
            # Above the limit: brake no harder than a stop within the room left needs (a limit
            # that drops as a risk cell appears uses up the reaction-time buffer); no room left:
            # brake hardest.
            room = conflict_distance_m - cfg.stop_margin_m
            needed = speed_mps * speed_mps / (2.0 * room) if room > 0.0 else math.inf
            toward_limit = max(toward_limit, -needed)
        return max(min(free, toward_limit), -cfg.max_brake_mps2)

    def plan_sources(
        self,
        sources_xy_m: NDArray[np.float64],
        source_radius_m: float | NDArray[np.float64],
        ego_pose: tuple[float, float, float],
        speed_mps: float,
        desired_speed_mps: float,
    ) -> SpeedPlan:
        """Plan from explicit sources (risk-cell centres, or the oracle's true pedestrians)."""
        if sources_xy_m.shape[0] == 0:
            s_star = limit = math.inf
        elif sources_xy_m.shape[0] <= _FEW_SOURCES:
            s_star, limit = _few_sources(sources_xy_m, source_radius_m, ego_pose, speed_mps, self.config)
        else:
            u, d = _path_frame(sources_xy_m, ego_pose, self.config)
            s_star = _first_conflict(u, d, source_radius_m, speed_mps, self.config)
            limit = _admissible(u, d, source_radius_m, self.config)
        accel = self.command(limit, s_star, speed_mps, desired_speed_mps)
        return SpeedPlan(accel, s_star, limit, int(sources_xy_m.shape[0]))

    def plan(
        self,
        estimate: MapEstimate,
        speed_mps: float,
        desired_speed_mps: float,
        vehicles: Sequence[VehicleBox] = (),
        pedestrians: Sequence[tuple[float, float]] = (),
    ) -> SpeedPlan:
        """Plan from a map estimate and the frame's detections.

        The sources are the estimate's risk cells at ``config.risk_threshold`` under
        ``config.hidden_rule`` and the pedestrians the ego sees.

        Parameters
        ----------
        estimate : MapEstimate
            The mapper's output; its ``ego_pose`` places the path.
        speed_mps, desired_speed_mps : float
            Ego speed and cruising speed [m/s].
        vehicles : sequence of (x_m, y_m, heading_rad, length_m, width_m)
            Tracked cars (their cells are not pedestrians).
        pedestrians : sequence of (x_m, y_m)
            Detected pedestrians' centres [m].
        """
        cfg = self.config
        cells = risk_sources_from_estimate(
            estimate,
            cfg.hidden_rule,
            cfg.risk_threshold,
            vehicles,
            cfg.vehicle_margin_m,
            self.corridor_xy_m(estimate.ego_pose, speed_mps),
        )
        radius: float | NDArray[np.float64] = estimate.geometry.resolution_m / 2
        sources = cells
        if len(pedestrians):
            sources = np.concatenate([cells, np.asarray(pedestrians, dtype=float).reshape(-1, 2)])
            radii = np.full(sources.shape[0], cfg.detection_margin_m)
            radii[: cells.shape[0]] = radius
            radius = radii
        return self.plan_sources(sources, radius, estimate.ego_pose, speed_mps, desired_speed_mps)
