"""Ray casting against segments and discs: where each beam first hits something.

Vectorised over beams; never touches a grid. Obstacles are given as line segments (rectangle
edges) and discs (pedestrians). ``ray_step_reference`` is a deliberately plain per-beam stepping
loop kept as the reference for tests and benchmarks.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "beam_angles",
    "beam_directions",
    "cast_rays",
    "first_hit_distances",
    "first_hit_distances_batch",
    "ray_step_reference",
    "segments_from_rectangles",
    "sweep_segment_distances",
]

FloatArray = NDArray[np.float64]


def segments_from_rectangles(corners_xy_m: ArrayLike) -> FloatArray:
    """Edges of polygons given by their corners.

    Parameters
    ----------
    corners_xy_m : array_like of shape (n, k, 2)
        Corners of n polygons, in order.

    Returns
    -------
    ndarray of shape (n * k, 2, 2)
        Segments ``[start, end]``.
    """
    c = np.asarray(corners_xy_m, dtype=float)
    if c.size == 0:
        return np.zeros((0, 2, 2))
    return np.stack([c, np.roll(c, -1, axis=1)], axis=2).reshape(-1, 2, 2)


def cast_rays(
    origin_xy_m: ArrayLike,
    angles_rad: ArrayLike,
    max_range_m: float,
    segments_xy_m: ArrayLike,
    discs_xyr_m: ArrayLike,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Range to the first obstacle along each beam.

    Parameters
    ----------
    origin_xy_m : array_like of shape (2,)
        Sensor origin [m].
    angles_rad : array_like of shape (B,)
        Beam directions [rad].
    max_range_m : float
        Beams that hit nothing within this range return it, with ``hit`` False.
    segments_xy_m : array_like of shape (S, 2, 2)
        Blocking segments ``[start, end]`` [m].
    discs_xyr_m : array_like of shape (D, 3)
        Blocking discs ``(x, y, radius)`` [m].

    Returns
    -------
    ranges_m : ndarray of shape (B,)
    hit : ndarray of shape (B,), bool
    """
    origin = np.asarray(origin_xy_m, dtype=float)
    angles = np.asarray(angles_rad, dtype=float)
    best = first_hit_distances(origin, np.cos(angles), np.sin(angles), segments_xy_m, discs_xyr_m)
    hit = best <= max_range_m
    return np.where(hit, best, float(max_range_m)), hit


def first_hit_distances(
    origin_xy_m: NDArray[np.float64],
    dx: NDArray[np.float64],
    dy: NDArray[np.float64],
    segments_xy_m: ArrayLike,
    discs_xyr_m: ArrayLike,
) -> FloatArray:
    """Distance along each unit direction ``(dx, dy)`` to the first obstacle, inf where none.

    The kernel of :func:`cast_rays`, for callers that already hold the beams' directions.
    """
    best = np.full(dx.shape, np.inf)
    seg = np.asarray(segments_xy_m, dtype=float).reshape(-1, 2, 2)
    if seg.shape[0]:
        qx = seg[:, 0, 0] - origin_xy_m[0]
        qy = seg[:, 0, 1] - origin_xy_m[1]
        sx = seg[:, 1, 0] - seg[:, 0, 0]
        sy = seg[:, 1, 1] - seg[:, 0, 1]
        dx_col, dy_col = dx[:, None], dy[:, None]
        # Ray p + t d meets segment q + u s where t = (q x s) / (d x s), u = (q x d) / (d x s).
        denom = dx_col * sy - dy_col * sx
        q_cross_s = qx * sy - qy * sx
        q_cross_d = qx * dy_col - qy * dx_col
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.divide(q_cross_s, denom)
            u = np.divide(q_cross_d, denom, out=q_cross_d)
        # A parallel beam (denom = 0) has u = +-inf or nan, never in [0, 1]: no test of its own.
        ok = t >= 0
        ok &= u >= 0
        ok &= u <= 1
        best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))

    discs = np.asarray(discs_xyr_m, dtype=float).reshape(-1, 3)
    if discs.shape[0]:
        cx = discs[:, 0] - origin_xy_m[0]
        cy = discs[:, 1] - origin_xy_m[1]
        r = discs[:, 2]
        proj = dx[:, None] * cx[None, :] + dy[:, None] * cy[None, :]
        c2 = cx * cx + cy * cy - r * r
        disc = proj * proj - c2[None, :]
        with np.errstate(invalid="ignore"):
            root = np.sqrt(disc)
        t_near = proj - root
        # An origin inside a disc sees it at range 0.
        t_hit = np.where(c2[None, :] <= 0, 0.0, t_near)
        ok = (disc >= 0) & (t_hit >= 0)
        best = np.minimum(best, np.where(ok, t_hit, np.inf).min(axis=1))
    return best


def first_hit_distances_batch(
    origins_xy_m: NDArray[np.float64],
    dx: NDArray[np.float64],
    dy: NDArray[np.float64],
    segments_xy_m: NDArray[np.float64],
    discs_xyr_m: NDArray[np.float64],
) -> FloatArray:
    """:func:`first_hit_distances` of T scans at once, the same distances bit for bit.

    Parameters
    ----------
    origins_xy_m : ndarray of shape (T, 2)
    dx, dy : ndarray of shape (T, B)
        Unit directions of each scan's beams.
    segments_xy_m : ndarray of shape (T, S, 2, 2)
        Each scan's segments; rows of NaN stand for none (scans with fewer segments).
    discs_xyr_m : ndarray of shape (T, D, 3)
        Each scan's discs, NaN rows likewise.

    Returns
    -------
    ndarray of shape (T, B)
        Distance to the first obstacle, inf where none.
    """
    best = np.full(dx.shape, np.inf)
    ox, oy = origins_xy_m[:, 0, None], origins_xy_m[:, 1, None]
    seg = segments_xy_m
    if seg.shape[1]:
        # The arithmetic of first_hit_distances with a leading scan axis (NaN rows never hit),
        # laid out (scan, segment, beam): the long beam axis innermost, a segment's values
        # broadcast along it, and the minimum taken across rows.
        qx = (seg[:, :, 0, 0] - ox)[:, :, None]
        qy = (seg[:, :, 0, 1] - oy)[:, :, None]
        sx = (seg[:, :, 1, 0] - seg[:, :, 0, 0])[:, :, None]
        sy = (seg[:, :, 1, 1] - seg[:, :, 0, 1])[:, :, None]
        dx_row, dy_row = dx[:, None, :], dy[:, None, :]
        denom = dx_row * sy - dy_row * sx
        q_cross_s = qx * sy - qy * sx
        q_cross_d = qx * dy_row - qy * dx_row
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.divide(q_cross_s, denom)
            u = np.divide(q_cross_d, denom, out=q_cross_d)
        ok = t >= 0
        ok &= u >= 0
        ok &= u <= 1
        best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
    discs = discs_xyr_m
    if discs.shape[1]:
        cx = (discs[:, :, 0] - ox)[:, None, :]
        cy = (discs[:, :, 1] - oy)[:, None, :]
        r = discs[:, :, 2][:, None, :]
        proj = dx[:, :, None] * cx + dy[:, :, None] * cy
        c2 = cx * cx + cy * cy - r * r
        disc = proj * proj - c2
        with np.errstate(invalid="ignore"):
            root = np.sqrt(disc)
        t_near = proj - root
        with np.errstate(invalid="ignore"):
            t_hit = np.where(c2 <= 0, 0.0, t_near)
            ok = (disc >= 0) & (t_hit >= 0)
        best = np.minimum(best, np.where(ok, t_hit, np.inf).min(axis=2))
    return best


@lru_cache(maxsize=8)
def beam_angles(n_beams: int) -> FloatArray:
    """Directions of a lidar's ``n_beams`` beams, beam ``k`` at ``-pi + k 2 pi / n_beams`` [rad]
    (read-only; computed once, looked up on every scan)."""
    angles = np.asarray(-np.pi + (2.0 * np.pi / n_beams) * np.arange(n_beams), dtype=np.float64)
    angles.flags.writeable = False
    return angles


@lru_cache(maxsize=8)
def beam_directions(n_beams: int) -> tuple[FloatArray, FloatArray]:
    """Cosine and sine of each :func:`beam_angles` direction (read-only)."""
    angles = beam_angles(n_beams)
    cos, sin = np.cos(angles), np.sin(angles)
    cos.flags.writeable = False
    sin.flags.writeable = False
    return cos, sin


def sweep_segment_distances(
    origin_xy_m: NDArray[np.float64],
    n_beams: int,
    segments_xy_m: NDArray[np.float64],
    front_faces_of_ccw_polygons: bool = True,
) -> FloatArray:
    """:func:`first_hit_distances` against segments for a full sweep, testing only nearby beams.

    The beams are the lidar's: beam ``k`` at ``-pi + k 2 pi / n_beams``. Each segment is tested
    only against the beams within its angular extent seen from the origin (one beam more on each
    side), and, for edges of counter-clockwise polygons seen from outside, only when it faces
    the origin (a ray leaving a convex polygon's outside meets a front face first). The
    distances are those of :func:`first_hit_distances` (the same intersection formula, beam by
    beam); the work scales with the angle the obstacles subtend, not beams x segments.

    Parameters
    ----------
    origin_xy_m : ndarray of shape (2,)
    n_beams : int
    segments_xy_m : ndarray of shape (S, 2, 2)
        Segments ``[start, end]`` [m].
    front_faces_of_ccw_polygons : bool
        Drop back faces (edges whose outward normal, for a counter-clockwise polygon, points away
        from the origin). Only valid for such edges with the origin outside every polygon.

    Returns
    -------
    ndarray of shape (n_beams,)
        Distance to the first segment per beam, inf where none.
    """
    best = np.full(n_beams, np.inf)
    seg = np.asarray(segments_xy_m, dtype=float).reshape(-1, 2, 2)
    if not seg.shape[0]:
        return best
    # One row per quantity, one column per segment: q (start relative to the origin), s (start
    # to end), q x s; the columns are then selected and repeated per beam all at once.
    par = np.empty((5, seg.shape[0]))
    par[:2] = (seg[:, 0, :] - np.asarray(origin_xy_m, dtype=float)[:2]).T
    par[2:4] = (seg[:, 1, :] - seg[:, 0, :]).T
    qx, qy, sx, sy = par[0], par[1], par[2], par[3]
    np.subtract(qx * sy, qy * sx, out=par[4])
    if front_faces_of_ccw_polygons:
        # Outward normal of a CCW edge is (sy, -sx); the origin is in front when -q . n > 0.
        par = par[:, -par[4] > 0]
        if not par.shape[1]:
            return best
        qx, qy, sx, sy = par[0], par[1], par[2], par[3]
    step = 2.0 * np.pi / n_beams
    a0 = np.arctan2(qy, qx)
    a1 = np.arctan2(qy + sy, qx + sx)
    delta = np.mod(a1 - a0 + np.pi, 2.0 * np.pi) - np.pi
    lo = np.minimum(a0, a0 + delta)
    k_lo = np.floor((lo + np.pi) / step).astype(np.int64) - 1
    counts = np.ceil(np.abs(delta) / step).astype(np.int64) + 3
    ends = np.cumsum(counts)
    # Segment i tests beams k_lo[i], k_lo[i] + 1, ... (counts[i] of them), modulo n_beams.
    beam = np.repeat(k_lo - (ends - counts), counts)
    beam += np.arange(int(ends[-1]))
    beam %= n_beams
    pair = np.repeat(par, counts, axis=1)
    qxi, qyi, sxi, syi, q_cross_s = pair[0], pair[1], pair[2], pair[3], pair[4]
    cos_a, sin_a = beam_directions(n_beams)
    dx, dy = cos_a[beam], sin_a[beam]
    denom = dx * syi - dy * sxi
    with np.errstate(divide="ignore", invalid="ignore"):
        t = q_cross_s / denom
        u = (qxi * dy - qyi * dx) / denom
    ok = t >= 0
    ok &= u >= 0
    ok &= u <= 1
    np.minimum.at(best, beam[ok], t[ok])
    return best


def ray_step_reference(
    origin_xy_m: ArrayLike,
    angles_rad: ArrayLike,
    max_range_m: float,
    rectangles_corners_xy_m: ArrayLike,
    discs_xyr_m: ArrayLike,
    step_m: float = 0.05,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Plain per-beam stepping loop: walk each beam in ``step_m`` steps until inside an obstacle.

    Rectangles are convex polygons given by corners (n, 4, 2), counter-clockwise. Accurate to
    ``step_m``. Only for tests and benchmarks.
    """
    origin = np.asarray(origin_xy_m, dtype=float)
    polys = np.asarray(rectangles_corners_xy_m, dtype=float).reshape(-1, 4, 2)
    discs = np.asarray(discs_xyr_m, dtype=float).reshape(-1, 3)
    ranges, hits = [], []
    for angle in np.asarray(angles_rad, dtype=float):
        c, s = float(np.cos(angle)), float(np.sin(angle))
        r, found = 0.0, False
        while r <= max_range_m:
            px, py = origin[0] + r * c, origin[1] + r * s
            for poly in polys:
                inside = True
                for k in range(4):
                    ax, ay = poly[k]
                    bx, by = poly[(k + 1) % 4]
                    if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < 0:
                        inside = False
                        break
                if inside:
                    found = True
                    break
            if not found:
                for x, y, rad in discs:
                    if (px - x) ** 2 + (py - y) ** 2 <= rad * rad:
                        found = True
                        break
            if found:
                break
            r += step_m
        ranges.append(r if found else max_range_m)
        hits.append(found)
    return np.array(ranges), np.array(hits)
