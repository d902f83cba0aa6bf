"""Scene geometry of the simulated crosswalk and its per-trial variation.

:class:`SceneConfig` is one street: lanes, kerb, crosswalk, bus-stop shelter, building facades (with
gaps) and an optional parked car. :class:`SceneVariation` holds the ranges from which
:func:`draw_scene` draws a new street for every trial, so that the static map around the driver has
to be inferred rather than looked up from the distance to the crosswalk. The ranges and
their sources are in ``docs/simulator.md``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from dataclasses import dataclass

import numpy as np

from pasmap.geometry import Rectangle
from pasmap.trajectory import Crosswalk, Episode

__all__ = ["SCENE_LABEL", "SceneConfig", "SceneVariation", "draw_scene", "scene_from_episode"]

#: Key of ``Episode.labels`` that holds the trial's scene as JSON (see :func:`scene_from_episode`).
SCENE_LABEL = "scene"


def _check_range(name: str, value: tuple[float, float], lo: float, hi: float) -> None:
    if len(value) != 2 or not (lo <= value[0] <= value[1] <= hi):
        raise ValueError(f"{name} must be an interval (low, high) with {lo} <= low <= high <= {hi}, got {value}")


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _check_positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class SceneConfig:
    """Road, crosswalk, bus-stop, facade and parked-car geometry in the world frame (road along +x) [m].

    Two same-direction lanes: the human-driven car in the right lane (centre ``right_lane_center_y_m``),
    the ego in the left lane. The right kerb is at ``right_kerb_y_m`` (sidewalk below it), the left
    road edge at ``left_edge_y_m``. The crosswalk band is ``crosswalk_width_m`` wide, centred at
    ``crosswalk_center_x_m``; the bus-stop shelter stands on the right sidewalk just before it.
    Facades run along both sides, interrupted by ``*_facade_gaps_x_m`` (side streets, driveways).
    A car may stand parked in a lay-by on the right sidewalk, centred at ``parked_car_center_x_m``.
    """

    lane_width_m: float = 3.5
    right_lane_center_y_m: float = -1.75
    left_lane_center_y_m: float = 1.75
    right_kerb_y_m: float = -3.5
    left_edge_y_m: float = 3.5
    crosswalk_center_x_m: float = 60.0
    crosswalk_width_m: float = 4.0
    bus_stop_center_x_m: float = 55.5
    bus_stop_center_y_m: float = -4.6
    bus_stop_length_m: float = 4.0
    bus_stop_depth_m: float = 1.5
    vehicle_length_m: float = 4.5
    vehicle_width_m: float = 1.8
    #: Driver's eye in the car's body frame (x forward, y left) [m]: left-hand drive, mid-cabin.
    driver_eye_offset_m: tuple[float, float] = (-0.3, 0.35)
    #: Building facades along both sides of the street, this far from the road edge (0 = none).
    #: An urban street has them; they also keep the image similarity meaningful, since psi is
    #: degenerate for maps with no occupied cell (see docs/simulator.md).
    building_setback_m: float = 5.0
    building_depth_m: float = 3.0
    building_span_x_m: tuple[float, float] = (-50.0, 200.0)
    #: Gaps (x intervals) in the right-hand and left-hand facades [m].
    right_facade_gaps_x_m: tuple[tuple[float, float], ...] = ()
    left_facade_gaps_x_m: tuple[tuple[float, float], ...] = ()
    #: Centre x of a car parked in a lay-by on the right sidewalk (None: no parked car) [m]. Its
    #: road-side edge is ``parked_car_kerb_gap_m`` behind the kerb line.
    parked_car_center_x_m: float | None = None
    parked_car_kerb_gap_m: float = 0.2

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "lane_width_m",
            "crosswalk_width_m",
            "bus_stop_length_m",
            "bus_stop_depth_m",
            "vehicle_length_m",
            "vehicle_width_m",
        )
        eps = 1e-9
        if abs(self.right_lane_center_y_m - self.lane_width_m / 2 - self.right_kerb_y_m) > eps:
            raise ValueError("SceneConfig: right_kerb_y_m must be lane_width_m/2 to the right of the right lane centre")
        if abs(self.left_lane_center_y_m - self.right_lane_center_y_m - self.lane_width_m) > eps:
            raise ValueError("SceneConfig: the left lane centre must be one lane width left of the right lane centre")
        if abs(self.left_lane_center_y_m + self.lane_width_m / 2 - self.left_edge_y_m) > eps:
            raise ValueError("SceneConfig: left_edge_y_m must be lane_width_m/2 left of the left lane centre")
        if self.bus_stop_center_y_m + self.bus_stop_depth_m / 2 > self.right_kerb_y_m + eps:
            raise ValueError("SceneConfig: the bus stop must stand on the right sidewalk (below right_kerb_y_m)")
        if self.bus_stop_center_x_m + self.bus_stop_length_m / 2 > self.crosswalk_near_x_m + eps:
            raise ValueError("SceneConfig: the bus stop must end before the crosswalk's near edge")
        if not (self.building_setback_m >= 0 and self.building_depth_m > 0):
            raise ValueError("SceneConfig: building_setback_m must be >= 0 and building_depth_m > 0")
        if self.building_span_x_m[0] >= self.building_span_x_m[1]:
            raise ValueError("SceneConfig: building_span_x_m must be an interval (low, high)")
        shelter_back_y_m = self.bus_stop_center_y_m - self.bus_stop_depth_m / 2
        if self.building_setback_m > 0 and self.right_kerb_y_m - self.building_setback_m > shelter_back_y_m - 1.5:
            raise ValueError("SceneConfig: buildings must leave 1.5 m behind the bus stop for the pedestrian")
        if self.vehicle_width_m > self.lane_width_m:
            raise ValueError("SceneConfig: vehicle_width_m must not exceed lane_width_m")
        for name in ("right_facade_gaps_x_m", "left_facade_gaps_x_m"):
            for gap in getattr(self, name):
                if len(gap) != 2 or not gap[0] < gap[1]:
                    raise ValueError(f"SceneConfig.{name}: every gap must be an interval (low, high), got {gap}")
        if self.parked_car_center_x_m is not None:
            car = self.parked_car()
            assert car is not None
            if car.center_x_m + car.length_m / 2 > self.bus_stop_center_x_m - self.bus_stop_length_m / 2 - 0.5:
                raise ValueError("SceneConfig: the parked car must stand at least 0.5 m before the bus stop")
            if self.building_setback_m > 0 and (
                self.right_kerb_y_m - self.building_setback_m > car.center_y_m - car.width_m / 2 - 0.5
            ):
                raise ValueError("SceneConfig: the parked car's lay-by must leave 0.5 m before the facade")

    @property
    def crosswalk_near_x_m(self) -> float:
        """x of the crosswalk edge that the cars reach first [m]."""
        return self.crosswalk_center_x_m - self.crosswalk_width_m / 2

    @property
    def crosswalk_far_x_m(self) -> float:
        """x of the crosswalk edge that the cars reach last [m]."""
        return self.crosswalk_center_x_m + self.crosswalk_width_m / 2

    @property
    def bus_stop_far_x_m(self) -> float:
        """x of the shelter's downstream end (towards the crosswalk) [m]."""
        return self.bus_stop_center_x_m + self.bus_stop_length_m / 2

    @property
    def bus_stop_back_y_m(self) -> float:
        """y of the shelter's back face (away from the road) [m]."""
        return self.bus_stop_center_y_m - self.bus_stop_depth_m / 2

    @property
    def bus_stop_kerb_setback_m(self) -> float:
        """Distance from the kerb line to the shelter's road-side face [m]."""
        return self.right_kerb_y_m - (self.bus_stop_center_y_m + self.bus_stop_depth_m / 2)

    def bus_stop(self) -> Rectangle:
        """The bus-stop shelter as a static occluder."""
        return Rectangle(
            self.bus_stop_center_x_m,
            self.bus_stop_center_y_m,
            self.bus_stop_length_m,
            self.bus_stop_depth_m,
            0.0,
        )

    def parked_car(self) -> Rectangle | None:
        """The car parked in a lay-by on the right sidewalk, or None."""
        if self.parked_car_center_x_m is None:
            return None
        y = self.right_kerb_y_m - self.parked_car_kerb_gap_m - self.vehicle_width_m / 2
        return Rectangle(self.parked_car_center_x_m, y, self.vehicle_length_m, self.vehicle_width_m, 0.0)

    def buildings(self) -> tuple[Rectangle, ...]:
        """Facade blocks on both sides of the street, split at the gaps (none when
        ``building_setback_m`` is 0)."""
        if self.building_setback_m == 0:
            return ()
        offset = self.building_setback_m + self.building_depth_m / 2
        out: list[Rectangle] = []
        for centre_y, gaps in (
            (self.right_kerb_y_m - offset, self.right_facade_gaps_x_m),
            (self.left_edge_y_m + offset, self.left_facade_gaps_x_m),
        ):
            for x0, x1 in _blocks(self.building_span_x_m, gaps):
                out.append(Rectangle((x0 + x1) / 2, centre_y, x1 - x0, self.building_depth_m, 0.0))
        return tuple(out)

    def occluders(self) -> tuple[Rectangle, ...]:
        """What blocks the drivers' view of the sidewalk: the shelter and the parked car if any."""
        car = self.parked_car()
        return (self.bus_stop(),) if car is None else (self.bus_stop(), car)

    def static_obstacles(self) -> tuple[Rectangle, ...]:
        """Everything static, for ``Episode.static_obstacles``: occluders first, then facades."""
        return (*self.occluders(), *self.buildings())

    def crosswalk(self) -> Crosswalk:
        """The crossing band: centre line across the road (pedestrians walk along +y)."""
        return Crosswalk((self.crosswalk_center_x_m, 0.0), math.pi / 2, self.crosswalk_width_m)

    def to_json(self) -> str:
        """The scene as JSON (floats round-trip exactly); the inverse is :meth:`from_json`."""
        return json.dumps({f.name: getattr(self, f.name) for f in dataclasses.fields(self)}, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> SceneConfig:
        """Rebuild a scene written by :meth:`to_json`."""
        raw = json.loads(text)
        for name in ("driver_eye_offset_m", "building_span_x_m"):
            raw[name] = tuple(raw[name])
        for name in ("right_facade_gaps_x_m", "left_facade_gaps_x_m"):
            raw[name] = tuple(tuple(g) for g in raw[name])
        return cls(**raw)


def _blocks(span: tuple[float, float], gaps: tuple[tuple[float, float], ...]) -> list[tuple[float, float]]:
    """The parts of ``span`` outside the gaps (gaps may overlap or stick out of the span)."""
    blocks = []
    x = span[0]
    for g0, g1 in sorted(gaps):
        if g0 > x:
            blocks.append((x, min(g0, span[1])))
        x = max(x, g1)
        if x >= span[1]:
            break
    if x < span[1]:
        blocks.append((x, span[1]))
    return [(a, b) for a, b in blocks if b - a > 1e-9]


@dataclass(frozen=True)
class SceneVariation:
    """Ranges from which every trial draws its own street (:func:`draw_scene`).

    All intervals are drawn uniformly; the lateral offset of the observed car in its lane is normal,
    truncated. Sources and assumptions are in ``docs/simulator.md``.

    Parameters
    ----------
    lane_width_range_m : (float, float)
        Lane width [m] (urban lanes about 3.0-3.6 m; the fixed scene has 3.5).
    lane_offset_sd_m, lane_offset_max_m : float
        The observed car's lateral offset from its lane centre, N(0, sd) clipped to +/- max [m]
        (positive: to the left).
    crosswalk_width_range_m : (float, float)
        Width of the crosswalk band [m].
    shelter_length_range_m, shelter_depth_range_m : (float, float)
        Size of the bus-stop shelter [m].
    shelter_kerb_setback_range_m : (float, float)
        From the kerb line to the shelter's road-side face [m].
    shelter_gap_range_m : (float, float)
        From the shelter's downstream end to the crosswalk's near edge [m].
    building_setback_range_m : (float, float)
        From the kerb (or left road edge) to the facade [m]; on the right it is raised where needed
        to leave 1.5 m of sidewalk behind the shelter.
    facade_block_length_range_m, facade_gap_length_range_m : (float, float)
        The facades alternate blocks and gaps (side streets, driveways) of these lengths [m].
    facade_gap_span_x_m : (float, float)
        Gaps start only inside this stretch, the part of the street the trials' grids and lidar
        reach [m]; outside it the facades are unbroken (fewer obstacles for the ray caster).
    parked_car_probability : float
        Share of trials with a car parked in a lay-by before the shelter.
    parked_car_gap_range_m : (float, float)
        From the parked car's front bumper to the shelter's upstream end [m].
    """

    lane_width_range_m: tuple[float, float] = (3.0, 3.6)
    lane_offset_sd_m: float = 0.15
    lane_offset_max_m: float = 0.3
    crosswalk_width_range_m: tuple[float, float] = (3.0, 5.0)
    shelter_length_range_m: tuple[float, float] = (3.0, 6.0)
    shelter_depth_range_m: tuple[float, float] = (1.2, 2.0)
    shelter_kerb_setback_range_m: tuple[float, float] = (0.2, 1.2)
    shelter_gap_range_m: tuple[float, float] = (0.3, 3.0)
    building_setback_range_m: tuple[float, float] = (4.5, 8.0)
    facade_block_length_range_m: tuple[float, float] = (20.0, 60.0)
    facade_gap_length_range_m: tuple[float, float] = (4.0, 12.0)
    facade_gap_span_x_m: tuple[float, float] = (-10.0, 110.0)
    parked_car_probability: float = 0.3
    parked_car_gap_range_m: tuple[float, float] = (1.0, 6.0)

    def __post_init__(self) -> None:
        _check_range("lane_width_range_m", self.lane_width_range_m, 2.5, 5.0)
        _check_range("crosswalk_width_range_m", self.crosswalk_width_range_m, 1.8, 10.0)
        _check_range("shelter_length_range_m", self.shelter_length_range_m, 1.0, 15.0)
        _check_range("shelter_depth_range_m", self.shelter_depth_range_m, 0.5, 4.0)
        _check_range("shelter_kerb_setback_range_m", self.shelter_kerb_setback_range_m, 0.0, 5.0)
        _check_range("shelter_gap_range_m", self.shelter_gap_range_m, 0.0, 10.0)
        _check_range("building_setback_range_m", self.building_setback_range_m, 0.5, 30.0)
        _check_range("facade_block_length_range_m", self.facade_block_length_range_m, 1.0, 500.0)
        _check_range("facade_gap_length_range_m", self.facade_gap_length_range_m, 0.0, 100.0)
        _check_range("facade_gap_span_x_m", self.facade_gap_span_x_m, -1e4, 1e4)
        _check_range("parked_car_gap_range_m", self.parked_car_gap_range_m, 0.5, 50.0)
        if not (self.lane_offset_sd_m >= 0 and self.lane_offset_max_m >= 0):
            raise ValueError("SceneVariation: lane_offset_sd_m and lane_offset_max_m must be >= 0")
        if not 0.0 <= self.parked_car_probability <= 1.0:
            raise ValueError(
                f"SceneVariation.parked_car_probability must be in [0, 1], got {self.parked_car_probability}"
            )


def draw_scene(base: SceneConfig, variation: SceneVariation, rng: np.random.Generator) -> tuple[SceneConfig, float]:
    """Draw one trial's street and the observed car's lateral offset in its lane.

    Always makes the same number of draws, so that the rest of the trial's stream does not depend on
    the scene. Vehicle size, eye point, crosswalk centre and facade span come from ``base``.

    Parameters
    ----------
    base : SceneConfig
    variation : SceneVariation
    rng : numpy.random.Generator

    Returns
    -------
    scene : SceneConfig
    lane_offset_m : float
        The observed car's offset from its lane centre (positive: left) [m].
    """
    v = variation
    u = rng.random(11)

    def between(r: tuple[float, float], q: float) -> float:
        return float(r[0] + (r[1] - r[0]) * q)

    w = between(v.lane_width_range_m, u[0])
    max_offset = min(v.lane_offset_max_m, (w - base.vehicle_width_m) / 2)
    offset = float(np.clip(v.lane_offset_sd_m * rng.standard_normal(), -max_offset, max_offset))
    cw_width = between(v.crosswalk_width_range_m, u[1])
    near_x = base.crosswalk_center_x_m - cw_width / 2
    length = between(v.shelter_length_range_m, u[2])
    depth = between(v.shelter_depth_range_m, u[3])
    setback = between(v.shelter_kerb_setback_range_m, u[4])
    gap = between(v.shelter_gap_range_m, u[5])
    kerb = -w
    shelter_x = near_x - gap - length / 2
    shelter_y = kerb - setback - depth / 2
    need = setback + depth + 1.5  # sidewalk left behind the shelter for the pedestrian
    lo, hi = v.building_setback_range_m
    building = between((max(lo, need), max(hi, need)), u[6])
    parked_x = None
    if u[7] < v.parked_car_probability:
        car_gap = between(v.parked_car_gap_range_m, u[8])
        parked_x = shelter_x - length / 2 - car_gap - base.vehicle_length_m / 2
        lay_by_back = kerb - base.parked_car_kerb_gap_m - base.vehicle_width_m
        building = max(building, kerb - lay_by_back + 0.5)
    gaps = []
    for q in (u[9], u[10]):
        gaps.append(_facade_gaps(v.facade_gap_span_x_m, v, q, rng))
    scene = dataclasses.replace(
        base,
        lane_width_m=w,
        right_lane_center_y_m=-w / 2,
        left_lane_center_y_m=w / 2,
        right_kerb_y_m=kerb,
        left_edge_y_m=w,
        crosswalk_width_m=cw_width,
        bus_stop_center_x_m=shelter_x,
        bus_stop_center_y_m=shelter_y,
        bus_stop_length_m=length,
        bus_stop_depth_m=depth,
        building_setback_m=building,
        right_facade_gaps_x_m=gaps[0],
        left_facade_gaps_x_m=gaps[1],
        parked_car_center_x_m=parked_x,
    )
    return scene, offset


#: Blocks and gaps drawn per facade (a fixed number of draws; the span is filled long before).
_N_FACADE_DRAWS = 12


def _facade_gaps(
    span: tuple[float, float], v: SceneVariation, phase: float, rng: np.random.Generator
) -> tuple[tuple[float, float], ...]:
    """Gaps starting inside ``span``, separated by blocks (a fixed number of draws)."""
    blocks = rng.uniform(*v.facade_block_length_range_m, _N_FACADE_DRAWS)
    lengths = rng.uniform(*v.facade_gap_length_range_m, _N_FACADE_DRAWS)
    gaps = []
    # Start part-way into the first block, so that the gaps do not line up with the span's start.
    x = span[0] + phase * blocks[0]
    for block, length in zip(blocks[1:], lengths[1:], strict=True):
        if x >= span[1] or length <= 0:
            break
        gaps.append((float(x), float(x + length)))
        x += length + block
    return tuple(gaps)


def scene_from_episode(episode: Episode) -> SceneConfig:
    """The street a simulated trial was driven in (stored in ``episode.labels["scene"]``).

    Raises
    ------
    KeyError
        If the episode does not come from the simulator.
    """
    return SceneConfig.from_json(episode.labels[SCENE_LABEL])
