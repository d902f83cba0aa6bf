"""Settings of the online occlusion mapper (one frozen dataclass, checked on construction)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pasmap.actionlets import WindowSpec
from pasmap.errors import PasmapError
from pasmap.lidar import InverseSensorModel, Lidar
from pasmap.pipeline import GridSpec
from pasmap.tracking import TrackerConfig
from pasmap.trajectory import Crosswalk

__all__ = ["FUSION_RULES", "MODES", "MapperConfig"]

MODES = ("filtered", "one_shot")
FUSION_RULES = ("log_odds_sum", "dempster_shafer")


@dataclass(frozen=True)
class MapperConfig:
    """How :class:`pasmap.online.OcclusionMapper` turns frames into maps.

    Attributes
    ----------
    world_size_m : float
        Side of the square, world-aligned grid kept around the ego [m] (default 80 m: the
        driver grid of a car 10 m ahead reaches about 45 m ahead of the ego).
    resolution_m : float
        Cell side of the world grid [m]; the grid origin snaps to multiples of it, so cells stay
        the same cells while the ego moves.
    lidar : Lidar
        Beam count and range of the ego's lidar (the frames' ranges must match it).
    inverse_sensor_model : InverseSensorModel
        Standard-grid probabilities (0.9 hit / 0.1 free / 0.5 unknown).
    driver_grid : GridSpec
        Each observed driver's own grid (the one the sensor model was fitted on).
    window : WindowSpec
        Feature history window (paper: 10 samples over 0.5 s).
    mode : {"filtered", "one_shot"}
        "one_shot" keeps no memory: each frame's map is the standard grid with the drivers'
        posteriors in hidden cells (the batch pipeline, frame by frame). "filtered" carries
        log-odds over time (decay towards the prior, lidar resets, driver evidence adds up).
    fusion : {"log_odds_sum", "dempster_shafer"}
        How several drivers' evidence in one cell is combined: the independent-evidence
        log-odds sum, or MAVOI's Dempster-Shafer rule with the pignistic probability.
    max_drivers : int
        At most this many tracked vehicles act as sensors in a frame, nearest to the ego
        first (1 = the single-driver method of the paper).
    memory_time_constant_s : float
        Time constant of the decay of a cell's log-odds towards its prior in "filtered" mode [s].
    evidence_gain : float or None
        Weight of one frame's driver evidence in "filtered" mode. None uses
        ``1 - exp(-dt / memory_time_constant_s)``: under constant evidence a cell then settles
        at the one-shot posterior instead of counting the same, highly correlated driver
        30 times a second.
    clamp_probability : (float, float)
        Bounds of the memory in hidden cells (OctoMap's 0.12 / 0.97).
    ds_ignorance : float
        Mass on the whole frame m(Omega) per driver in the Dempster-Shafer rule (MAVOI: 0.05).
    track_capacity : int
        Samples kept per track (ring buffer). A model of the approach summaries
        (:mod:`pasmap.approach`) needs the last 2 s: 128 samples hold 4.2 s at 30 Hz.
    max_gap_s : float
        A track silent for longer restarts its history window rather than interpolating over
        the gap [s].
    track_timeout_s : float
        A track not reported for this long is forgotten [s].
    crosswalk : Crosswalk or None
        Map context used when a frame brings none.
    tracker : TrackerConfig
        The constant-acceleration filter run over the positions of tracks reported without a
        speed (its ``position_noise_m`` is the noise assumed of those positions), and the bound
        on the speed deviation below which a track is settled enough to be a sensor.
    """

    world_size_m: float = 80.0
    resolution_m: float = 1.0
    lidar: Lidar = field(default_factory=Lidar)
    inverse_sensor_model: InverseSensorModel = field(default_factory=InverseSensorModel)
    driver_grid: GridSpec = field(default_factory=GridSpec)
    window: WindowSpec = field(default_factory=WindowSpec)
    mode: str = "filtered"
    fusion: str = "log_odds_sum"
    max_drivers: int = 8
    memory_time_constant_s: float = 1.0
    evidence_gain: float | None = None
    clamp_probability: tuple[float, float] = (0.12, 0.97)
    ds_ignorance: float = 0.05
    track_capacity: int = 128
    max_gap_s: float = 0.25
    track_timeout_s: float = 2.0
    crosswalk: Crosswalk | None = None
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise PasmapError(f"MapperConfig.mode must be one of {MODES}, got {self.mode!r}")
        if self.fusion not in FUSION_RULES:
            raise PasmapError(f"MapperConfig.fusion must be one of {FUSION_RULES}, got {self.fusion!r}")
        for name in ("world_size_m", "resolution_m", "memory_time_constant_s", "max_gap_s", "track_timeout_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise PasmapError(f"MapperConfig.{name} must be a positive number, got {value!r}")
        if round(self.world_size_m / self.resolution_m) < 2:
            raise PasmapError("MapperConfig: the world grid needs at least 2 x 2 cells")
        if int(self.max_drivers) != self.max_drivers or self.max_drivers < 0:
            raise PasmapError(f"MapperConfig.max_drivers must be a non-negative integer, got {self.max_drivers!r}")
        if self.evidence_gain is not None and not 0 < self.evidence_gain <= 1:
            raise PasmapError(f"MapperConfig.evidence_gain must lie in (0, 1], got {self.evidence_gain!r}")
        lo, hi = self.clamp_probability
        if not 0 < lo < self.inverse_sensor_model.p_unknown < hi < 1:
            raise PasmapError(
                f"MapperConfig.clamp_probability must satisfy 0 < lo < p_unknown < hi < 1, got {self.clamp_probability}"
            )
        if not 0 < self.ds_ignorance < 1:
            raise PasmapError(f"MapperConfig.ds_ignorance must lie in (0, 1), got {self.ds_ignorance!r}")
        if int(self.track_capacity) != self.track_capacity or self.track_capacity < self.window.n_samples:
            raise PasmapError(f"MapperConfig.track_capacity must be an integer >= {self.window.n_samples}")

    @property
    def n_cells_side(self) -> int:
        """Cells along each side of the world grid."""
        return int(round(self.world_size_m / self.resolution_m))
