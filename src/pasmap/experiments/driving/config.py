"""Every parameter of ``pasmap reproduce driving`` (one frozen dataclass, written to ``config.json``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from pasmap.errors import PasmapError
from pasmap.planning import PlannerConfig
from pasmap.sim.closed_loop import ClosedLoopConfig

__all__ = ["MAP_POLICIES", "PAIRED", "PHANTOM_TAU", "POLICIES", "REFERENCE", "DrivingConfig", "quick_config"]

#: Every policy, in report order. ``oracle`` reads the truth; the rest only the ego's sensors.
POLICIES = ("oracle", "ignore_occlusions", "phantom", "map_prior", "people_as_sensors", "best")
#: Policies whose risk threshold tau is chosen on validation trials (the fused map's policies).
MAP_POLICIES = ("map_prior", "people_as_sensors", "best")
#: Time lost is measured against this policy.
REFERENCE = "oracle"
#: The phantom baseline's tau: hidden cells (0.5) count (any tau <= 0.5 gives the same policy).
PHANTOM_TAU = 0.5
#: Paired time-lost differences reported (policy minus policy).
PAIRED = (("people_as_sensors", "phantom"), ("people_as_sensors", "map_prior"), ("best", "map_prior"))


@dataclass(frozen=True)
class DrivingConfig:
    """The closed-loop driving study.

    Attributes
    ----------
    n_trials : int
        Simulated trials, split by trial within each subject.
    seed : int
        Seeds the simulator, the split, the models and the bootstrap.
    train_fraction, validation_fraction : float
        Trials that fit the sensor models (open loop) and that choose tau and the best sensor
        model (closed loop); the rest are test trials.
    taus : tuple of float
        Risk thresholds tried for the map policies. The online mapper clamps hidden cells to
        at least 0.12, so a tau at or below 0.12 counts every hidden cell (the phantom rule).
    n_actions : int
        Actionlets of ``map_prior`` and ``people_as_sensors`` (calibrated k-means, the online
        mapper's default model).
    best_candidates : tuple of (family, k)
        Sensor models ``best`` is chosen from by validation frame AP, as ``reproduce
        sensor-models`` chooses (families of :mod:`pasmap.experiments.sensor_models`).
    max_duration_s : float
        Timeout of a trial [s].
    planner : PlannerConfig
        The planner's constants (tau and the hidden rule are set per policy).
    loop : ClosedLoopConfig
    n_bootstrap : int
    workers : int
        Local Dask worker processes.
    scheduler : str or None
        None: a local cluster; "synchronous": no Dask; else a scheduler address.
    trials_per_task : int
        Closed-loop trials per task.
    """

    n_trials: int = 150
    seed: int = 0
    train_fraction: float = 0.3
    validation_fraction: float = 0.3
    taus: tuple[float, ...] = (0.13, 0.2, 0.3)
    n_actions: int = 10
    best_candidates: tuple[tuple[str, int], ...] = (
        ("kmeans", 10),
        ("kmeans", 20),
        ("gmm", 10),
        ("gmm", 20),
        ("mlp", 0),
    )
    max_duration_s: float = 20.0
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    loop: ClosedLoopConfig = field(default_factory=ClosedLoopConfig)
    n_bootstrap: int = 2000
    workers: int = 2
    scheduler: str | None = None
    trials_per_task: int = 2

    def __post_init__(self) -> None:
        if self.n_trials < 10:
            raise PasmapError(f"--trials must be at least 10, got {self.n_trials}")
        if not (
            0 < self.train_fraction < 1
            and 0 < self.validation_fraction < 1
            and self.train_fraction + self.validation_fraction < 1
        ):
            raise PasmapError("train and validation fractions must lie in (0, 1) and leave test trials")
        if not self.taus or any(not 0 < t < 0.9 for t in self.taus) or len(set(self.taus)) != len(self.taus):
            raise PasmapError(f"taus must be distinct values in (0, 0.9), got {self.taus}")
        if self.n_actions < 1 or self.workers < 1 or self.trials_per_task < 1 or self.n_bootstrap < 10:
            raise PasmapError("n_actions, workers and trials_per_task must be at least 1, n_bootstrap at least 10")
        families = {"kmeans", "gmm", "mlp"}
        if not self.best_candidates or any(f not in families for f, _ in self.best_candidates):
            raise PasmapError(f"best_candidates must name families of {sorted(families)}, got {self.best_candidates}")
        if not 5.0 <= self.max_duration_s <= 60.0:
            raise PasmapError(f"max_duration_s must lie in [5, 60] s, got {self.max_duration_s}")


def quick_config(seed: int = 0) -> DrivingConfig:
    """A small run for smoke tests."""
    return DrivingConfig(
        n_trials=40,
        seed=seed,
        taus=(0.15, 0.3),
        best_candidates=(("kmeans", 10), ("gmm", 5)),
        n_actions=5,
        n_bootstrap=200,
    )
