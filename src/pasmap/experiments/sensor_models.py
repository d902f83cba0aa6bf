"""Driver sensor models compared on the simulator (``pasmap reproduce sensor-models``).

Which model of the observed driver extracts the most from its behaviour? Every candidate is the
same :class:`~pasmap.imputation.PeopleAsSensors` estimator with the calibrated options (driver
evidence fused into hidden cells, base-rate prior) and another sensor model:

- ``distance_only`` -- the reference: k-means actionlets of the distance to the crosswalk alone
  (where the car is, not how it moves);
- ``kmeans`` -- the paper's hard actionlets over distance, speeds and accelerations;
- ``gmm`` -- soft actionlets (Gaussian-mixture responsibilities);
- ``mlp`` -- a learned per-cell classifier turned into a likelihood ratio;
- ``approach`` / ``approach_mlp`` -- k-means actionlets / the learned classifier over the window
  features followed by the summaries of the approach so far (:mod:`pasmap.approach`: speed drop
  since the peak, 1 s and 2 s mean accelerations, time since the peak);
- ``kmeans_paper`` -- the paper's recipe as Table I runs it (k = 10, 0.5 s, every cell fused,
  hidden cells at 0.5), reported unchanged, never selected.

Histories of 0.5 s (the paper), 1 s (MAVOI), 2 s and 3 s are recomputed from the tracker's per-step
estimate (``EpisodeFrames.distance_m``/``speed_mps``/``accel_mps2``); every model is scored on the
same steps (those with a full 0.5 s window; a longer window is padded with the first estimate, as
a tracker that has just acquired the car would). The grid model x history x k x seed is fitted on
the training trials and scored on the validation trials as Dask tasks
(:func:`pasmap.experiments.engine.run_tasks`); each family keeps its configuration with the best
validation frame AP, warning thresholds are fixed on the validation trials, and only then are the
test trials mapped and scored, once, with the driver-evidence measures of
:mod:`pasmap.evaluation.driver_evidence`.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from pasmap.actionlets import WindowSpec, window_features
from pasmap.approach import model_inputs
from pasmap.errors import PasmapError
from pasmap.evaluation.driver_evidence import (
    TrialEvidence,
    average_precision_from_histograms,
    calibrate_thresholds,
    dense_histogram,
    driver_evidence_block,
    pedestrian_cells,
    score_histograms,
    threshold_rule,
    trial_evidence,
)
from pasmap.experiments.engine import check_scheduler, chunked, run_tasks
from pasmap.experiments.io import ensure_out_dir, markdown_table, report_written, write_json
from pasmap.experiments.simstudy import check_simulated_split
from pasmap.imputation import PeopleAsSensors
from pasmap.lidar import CellState
from pasmap.metrics import image_similarity_batch
from pasmap.pipeline import EpisodeFrames, MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study
from pasmap.splits import split_by_trial
from pasmap.trajectory import Episode
from pasmap.variants import FAMILIES, PAPER, ModelSpec, estimator_config

__all__ = [
    "SensorModelsConfig",
    "quick_config",
    "run",
    "run_from_args",
]

#: The reference family: where the car is, not how it moves.
REFERENCE = "distance_only"
#: What the models learn: the pedestrian layer or occupancy by anything.
TARGETS = ("pedestrians", "occupancy")
#: Reliability-diagram bins of pedestrian-cell probabilities.
N_RELIABILITY_BINS = 10


@dataclass(frozen=True)
class SensorModelsConfig:
    """Every parameter of ``pasmap reproduce sensor-models`` (written to ``config.json``).

    Attributes
    ----------
    n_trials, seed, train_fraction, validation_fraction
        As in :class:`pasmap.experiments.occupancy.OccupancyExperimentConfig` (same split).
    histories_s : tuple of float
        Feature windows [s] searched for the behaviour families.
    n_window_samples : int
        Speed and acceleration samples per window (10, as the paper's 0.5 s).
    kmeans_k, gmm_k : tuple of int
        Numbers of actionlets / mixture components searched (MAVOI went to 100).
    model_seeds : tuple of int
        Seeds of every grid point (offsets added to ``seed``); validation scores are averaged.
    fit_stride : int
        Every n-th valid training step is used to fit (neighbouring 30 Hz frames are near copies).
    threshold : float
        Occupancy threshold of psi.
    n_bootstrap : int
        Resamples of test trials for the paired intervals.
    workers : int
        Dask worker processes of the local cluster.
    scheduler : str or None
        None: a local cluster; "synchronous": no Dask; else a scheduler address.
    test_chunk : int
        Test trials per Dask task.
    families : tuple of str
        Families compared (the reference among them).
    target : {"pedestrians", "occupancy"}
        What the behaviour families and the reference learn: the pedestrian layer (ground truth
        without static obstacles and vehicles; the scene varies per trial, so static occupancy
        would otherwise swamp the pedestrian signal) or occupancy by anything (the paper).
        ``kmeans_paper`` always learns occupancy.
    mapping : MappingConfig
    """

    n_trials: int = 1440
    seed: int = 0
    train_fraction: float = 0.2
    validation_fraction: float = 0.1
    histories_s: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0)
    n_window_samples: int = 10
    kmeans_k: tuple[int, ...] = (5, 10, 20, 50, 100)
    gmm_k: tuple[int, ...] = (5, 10, 20, 50, 100)
    model_seeds: tuple[int, ...] = (0,)
    fit_stride: int = 3
    threshold: float = 0.6
    n_bootstrap: int = 1000
    workers: int = 2
    scheduler: str | None = None
    test_chunk: int = 8
    families: tuple[str, ...] = FAMILIES
    target: str = "pedestrians"
    mapping: MappingConfig = field(default_factory=MappingConfig)

    def __post_init__(self) -> None:
        if self.n_trials < 10:
            raise PasmapError(f"--trials must be at least 10, got {self.n_trials}")
        if not self.histories_s or min(self.histories_s) <= 0:
            raise PasmapError("histories_s must be positive")
        if min(self.kmeans_k + self.gmm_k) < 1:
            raise PasmapError("k candidates must be positive")
        if self.fit_stride < 1 or self.test_chunk < 1 or self.workers < 1:
            raise PasmapError("fit_stride, test_chunk and workers must be at least 1")
        if self.target not in TARGETS:
            raise PasmapError(f"target must be one of {TARGETS}, got {self.target!r}")
        if REFERENCE not in self.families or not set(self.families) <= set(FAMILIES) or len(set(self.families)) < 2:
            raise PasmapError(f"families must include {REFERENCE!r} and another of {FAMILIES}, got {self.families}")
        if len(set(self.families)) != len(self.families):
            raise PasmapError(f"families must not name a family twice, got {self.families}")

    def grid(self) -> list[ModelSpec]:
        """Every grid point searched on validation trials."""
        specs = []
        for s in self.model_seeds:
            seed_ = self.seed + s
            specs += [ModelSpec("distance_only", self.histories_s[0], k, seed_) for k in self.kmeans_k]
            for h in self.histories_s:
                specs += [ModelSpec("kmeans", h, k, seed_) for k in self.kmeans_k]
                specs += [ModelSpec("gmm", h, k, seed_) for k in self.gmm_k]
                specs.append(ModelSpec("mlp", h, 0, seed_))
                specs += [ModelSpec("approach", h, k, seed_) for k in self.kmeans_k]
                specs.append(ModelSpec("approach_mlp", h, 0, seed_))
        return [s for s in specs if s.family in self.families]


def quick_config(seed: int = 0) -> SensorModelsConfig:
    """A small configuration for smoke tests."""
    return SensorModelsConfig(
        n_trials=60,
        seed=seed,
        histories_s=(0.5, 1.0),
        kmeans_k=(2, 5),
        gmm_k=(3,),
        fit_stride=6,
        n_bootstrap=100,
        test_chunk=6,
    )


# --- data shared by the tasks ----------------------------------------------------------------


@dataclass(frozen=True)
class _TrialData:
    """What a task needs of one mapped trial (only the scored steps' maps)."""

    episode_id: str
    group: str
    time_s: NDArray[np.float64]
    signals: NDArray[np.float64]  # (3, T): distance, speed, acceleration (tracker estimate)
    steps: NDArray[np.int64]
    truth: NDArray[np.bool_]  # (n, rows, cols)
    cell_states: NDArray[np.int8]
    covered: NDArray[np.bool_]
    pedestrian_hidden_each: NDArray[np.bool_]  # (n, D)
    pedestrian_seen_each: NDArray[np.bool_]
    approach: NDArray[np.float64] | None = None  # (T, 4): approach summaries (pasmap.approach)


#: Target false-warning share of the warning thresholds (their 95% upper bound on validation trials).
WARNING_TARGET = 0.1


def _trial_data(frames: EpisodeFrames, stride: int = 1) -> _TrialData:
    steps = np.flatnonzero(frames.valid_step)[::stride]
    return _TrialData(
        frames.episode_id,
        frames.group,
        frames.time_s,
        np.stack([frames.distance_m, frames.speed_mps, frames.accel_mps2]),
        steps,
        frames.truth[steps],
        frames.cell_states[steps],
        frames.vehicle_cells[steps],
        frames.pedestrian_hidden_each[steps],
        frames.pedestrian_seen_each[steps],
        frames.approach_features,
    )


def _features(trial: _TrialData, history_s: float, n_samples: int, feature_set: str = "all") -> NDArray[np.float64]:
    d, v, a = trial.signals
    features, _ = window_features(trial.time_s, d, v, a, WindowSpec(history_s, n_samples))
    approach = None if trial.approach is None else trial.approach[trial.steps]
    return model_inputs(features[trial.steps], approach, feature_set)


@dataclass(frozen=True)
class _Shared:
    train: list[_TrialData]
    validation: list[_TrialData]
    mapping: MappingConfig
    n_window_samples: int
    threshold: float
    target: str = "occupancy"


def _evidence(trial: _TrialData, probabilities: dict[str, NDArray[np.float64]]) -> TrialEvidence:
    return trial_evidence(
        trial.episode_id,
        trial.group,
        trial.time_s[trial.steps],
        trial.truth,
        trial.cell_states == CellState.UNKNOWN,
        trial.covered,
        trial.pedestrian_hidden_each,
        trial.pedestrian_seen_each,
        probabilities,
    )


def _reliability(prob: NDArray[np.float64], label: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Per probability bin: count, positives, sum of probabilities; shape (3, N_RELIABILITY_BINS)."""
    bins = np.minimum((prob * N_RELIABILITY_BINS).astype(np.int64), N_RELIABILITY_BINS - 1)
    return np.stack(
        [
            np.bincount(bins, minlength=N_RELIABILITY_BINS).astype(float),
            np.bincount(bins, weights=label.astype(float), minlength=N_RELIABILITY_BINS),
            np.bincount(bins, weights=prob, minlength=N_RELIABILITY_BINS),
        ]
    )


@dataclass(frozen=True)
class ValidationResult:
    """A grid point's scores on the validation trials (and its cost)."""

    spec: ModelSpec
    trials: list[TrialEvidence]
    reliability: NDArray[np.float64]
    psi_mean: float
    n_fit_frames: int
    fit_s: float
    predict_s_per_frame: float

    @property
    def frame_ap(self) -> float:
        """Validation frame AP (pooled frames)."""
        hist = np.sum([score_histograms(t.frame_score["m"], t.frame_positive) for t in self.trials], axis=0)
        return float(average_precision_from_histograms(hist))

    @property
    def cell_ap(self) -> float:
        """Validation pedestrian-cell AP."""
        hist = np.sum([dense_histogram(t.cell_histograms["m"]) for t in self.trials], axis=0)
        return float(average_precision_from_histograms(hist))


def fit_spec(
    spec: ModelSpec, train: list[_TrialData], n_window_samples: int, target: str = "occupancy"
) -> PeopleAsSensors:
    """Fit one grid point on training trials (``target``: see :class:`SensorModelsConfig`)."""
    feature_set = estimator_config(spec).feature_set
    x = np.concatenate([_features(t, spec.history_s, n_window_samples, feature_set) for t in train])
    if target == "pedestrians" and spec.family != PAPER:
        y = np.concatenate([t.truth & ~t.covered for t in train])
    else:
        y = np.concatenate([t.truth for t in train])
    states = np.concatenate([t.cell_states for t in train])
    return PeopleAsSensors(estimator_config(spec)).fit(x, y, cell_states=states)


def _validate(spec: ModelSpec, shared: _Shared) -> ValidationResult:
    start = time.perf_counter()
    model = fit_spec(spec, shared.train, shared.n_window_samples, shared.target)
    fit_s = time.perf_counter() - start
    isd = shared.mapping.inverse_sensor_model
    trials, psi, reliability, n_frames = [], [], np.zeros((3, N_RELIABILITY_BINS)), 0
    start = time.perf_counter()
    for trial in shared.validation:
        features = _features(trial, spec.history_s, shared.n_window_samples, model.config.feature_set)
        prob = model.posterior(features, trial.cell_states, isd)
        trials.append(_evidence(trial, {"m": prob}))
        cells = pedestrian_cells(trial.cell_states == CellState.UNKNOWN, trial.covered)
        reliability += _reliability(prob[cells], trial.truth[cells])
        psi.append(image_similarity_batch(prob >= shared.threshold, trial.truth))
        n_frames += trial.steps.size
    predict_s = (time.perf_counter() - start) / max(n_frames, 1)
    n_fit = sum(t.steps.size for t in shared.train)
    return ValidationResult(spec, trials, reliability, float(np.concatenate(psi).mean()), n_fit, fit_s, predict_s)


def _map_chunk(episodes: list[Episode], mapping: MappingConfig) -> list[EpisodeFrames]:
    return [map_episode(e, mapping) for e in episodes]


@dataclass(frozen=True)
class _TestShared:
    models: dict[str, PeopleAsSensors]
    histories_s: dict[str, float]
    mapping: MappingConfig
    n_window_samples: int
    threshold: float


def _score_chunk(
    episodes: list[Episode], shared: _TestShared
) -> list[tuple[TrialEvidence, dict[str, NDArray[np.float64]]]]:
    out = []
    isd = shared.mapping.inverse_sensor_model
    for episode in episodes:
        trial = _trial_data(map_episode(episode, shared.mapping))
        probs = {
            name: model.posterior(
                _features(trial, shared.histories_s[name], shared.n_window_samples, model.config.feature_set),
                trial.cell_states,
                isd,
            )
            for name, model in shared.models.items()
        }
        psi = {name: image_similarity_batch(p >= shared.threshold, trial.truth) for name, p in probs.items()}
        out.append((_evidence(trial, probs), psi))
    return out


def _select(results: list[ValidationResult]) -> tuple[dict[str, ModelSpec], list[dict[str, Any]]]:
    """Per family the (history, k) with the best validation frame AP averaged over seeds."""
    rows: dict[tuple[str, float, int], list[ValidationResult]] = {}
    for r in results:
        rows.setdefault((r.spec.family, r.spec.history_s, r.spec.k), []).append(r)
    table: list[dict[str, Any]] = []
    for (family, h, k), rs in rows.items():
        table.append(
            {
                "family": family,
                "history_s": h,
                "k": k,
                "validation_frame_ap": float(np.mean([r.frame_ap for r in rs])),
                "validation_pedestrian_cell_ap": float(np.mean([r.cell_ap for r in rs])),
                "validation_psi_avg": float(np.mean([r.psi_mean for r in rs])),
                "fit_s_per_frame": float(np.mean([r.fit_s / max(r.n_fit_frames, 1) for r in rs])),
                "predict_s_per_frame": float(np.mean([r.predict_s_per_frame for r in rs])),
            }
        )
    chosen: dict[str, ModelSpec] = {}
    for family in FAMILIES:
        candidates = [row for row in table if row["family"] == family]
        if not candidates:
            continue
        best = max(candidates, key=lambda row: (round(row["validation_frame_ap"], 12), -row["history_s"], -row["k"]))
        seed0 = min(r.spec.seed for r in rows[(family, best["history_s"], best["k"])])
        chosen[family] = ModelSpec(family, best["history_s"], best["k"], seed0)
    return chosen, table


def run(config: SensorModelsConfig, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run the comparison and write ``sensor_models.json``/``.md`` and the figures; returns the table."""
    out = ensure_out_dir(out_dir)
    timings: dict[str, float] = {}
    started = t = time.perf_counter()
    engine: dict[str, Any] = {"scheduler": config.scheduler, "workers": config.workers, "progress": progress}
    episodes = simulate_study(StudyConfig(n_trials=config.n_trials), seed=config.seed, progress=progress)
    split = split_by_trial([e.group for e in episodes], config.train_fraction, config.validation_fraction, config.seed)
    fit_episodes = [episodes[i] for i in split["train"] + split["validation"]]
    frames = [
        f
        for chunk in run_tasks(
            _map_chunk, chunked(fit_episodes, config.test_chunk), config.mapping, desc="mapping train/val", **engine
        )
        for f in chunk
    ]
    n_train = len(split["train"])
    shared = _Shared(
        train=[_trial_data(f, config.fit_stride) for f in frames[:n_train]],
        validation=[_trial_data(f) for f in frames[n_train:]],
        mapping=config.mapping,
        n_window_samples=config.n_window_samples,
        threshold=config.threshold,
        target=config.target,
    )
    del frames
    timings["simulate_and_map_s"] = time.perf_counter() - t
    t = time.perf_counter()
    grid = config.grid()
    validation = run_tasks(_validate, grid, shared, desc="sensor-model sweep", **engine)  # type: ignore[arg-type]
    timings["sweep_s"] = time.perf_counter() - t
    chosen, grid_table = _select(validation)
    paper = ModelSpec(PAPER, 0.5, 10, config.seed)
    with threadpool_limits(limits=1):  # as in the tasks: same sums, no oversubscribed cores
        paper_val = _validate(paper, shared)
    val_by_name: dict[str, ValidationResult] = {
        f: next(r for r in validation if r.spec == s) for f, s in chosen.items()
    }
    val_by_name[PAPER] = paper_val
    chosen[PAPER] = paper
    best = max((f for f in chosen if f not in (REFERENCE, PAPER)), key=lambda f: val_by_name[f].frame_ap)

    # Warning thresholds on validation trials only.
    val_trials = [
        TrialEvidence(
            t0.episode_id,
            t0.group,
            t0.time_s,
            t0.frame_positive,
            t0.pedestrian_hidden,
            t0.pedestrian_seen,
            {name: r.trials[i].frame_score["m"] for name, r in val_by_name.items()},
            {name: r.trials[i].cell_histograms["m"] for name, r in val_by_name.items()},
        )
        for i, t0 in enumerate(paper_val.trials)
    ]
    methods = [REFERENCE, *[f for f in FAMILIES if f != REFERENCE and f in chosen], PAPER]
    thresholds = calibrate_thresholds(val_trials, methods, WARNING_TARGET)  # Clopper-Pearson bound within target
    rule = threshold_rule(val_trials)

    t = time.perf_counter()
    fit_times = {}
    models = {}
    for name in methods:
        start = time.perf_counter()
        with threadpool_limits(limits=1):
            models[name] = fit_spec(chosen[name], shared.train, config.n_window_samples, config.target)
        fit_times[name] = time.perf_counter() - start
    timings["refit_s"] = time.perf_counter() - t
    t = time.perf_counter()
    test_shared = _TestShared(
        models, {n: chosen[n].history_s for n in methods}, config.mapping, config.n_window_samples, config.threshold
    )
    test_episodes = [episodes[i] for i in split["test"]]
    del episodes
    scored = [
        r
        for chunk in run_tasks(
            _score_chunk,
            chunked(test_episodes, config.test_chunk),
            test_shared,
            desc="mapping and scoring test",
            **engine,
        )
        for r in chunk
    ]
    timings["test_s"] = time.perf_counter() - t
    test_trials = [e for e, _ in scored]
    block = driver_evidence_block(
        test_trials, methods, REFERENCE, thresholds, config.n_bootstrap, config.seed, WARNING_TARGET
    )
    n_fit = sum(t.steps.size for t in shared.train)
    for name in methods:
        row = next(
            (
                r
                for r in grid_table
                if (r["family"], r["history_s"], r["k"])
                == (chosen[name].family, chosen[name].history_s, chosen[name].k)
            ),
            None,
        )
        block["methods"][name].update(  # type: ignore[index]
            {
                "psi_avg": float(np.concatenate([psi[name] for _, psi in scored]).mean()),
                "fit_s_per_frame": fit_times[name] / max(n_fit, 1),
                "predict_s_per_frame": row["predict_s_per_frame"] if row else val_by_name[name].predict_s_per_frame,
                "history_s": chosen[name].history_s,
                "k": chosen[name].k,
                "validation_frame_ap": val_by_name[name].frame_ap,
            }
        )
    table: dict[str, Any] = {
        "driver_evidence": block,
        "best": best,
        "selection": {
            "criterion": "validation frame AP (mean over seeds)",
            "chosen": {n: {"history_s": s.history_s, "k": s.k, "seed": s.seed} for n, s in chosen.items()},
        },
        "grid": grid_table,
        "reliability_validation": {n: r.reliability.tolist() for n, r in val_by_name.items()},
        "warning_threshold_rule": rule,
        "target": config.target,
        "seed": config.seed,
        "n_trials": config.n_trials,
        "n_train_trials": len(split["train"]),
        "n_validation_trials": len(split["validation"]),
        "n_test_trials": len(split["test"]),
        "n_fit_frames": int(n_fit),
    }
    timings["total_s"] = time.perf_counter() - started
    from pasmap.experiments import sensor_models_plots

    sensor_models_plots.write_figures(out, table)
    write_json(out / "sensor_models.json", table)
    (out / "sensor_models.md").write_text(sensor_models_markdown(table), encoding="utf-8")
    write_json(out / "config.json", {"experiment": "sensor-models", **asdict(config)})
    write_json(out / "timings.json", {k: round(v, 3) for k, v in timings.items()})
    return table


def sensor_models_markdown(table: dict[str, Any]) -> str:
    """The comparison as Markdown: metrics per model, paired differences, the grid."""
    block = table["driver_evidence"]
    ref = block["reference"]
    text = "# Driver sensor models: what the driver's behaviour adds\n\n"
    text += (
        f"Seed {table['seed']}, {table['n_trials']} trials ({table['n_train_trials']} train, "
        f"{table['n_validation_trials']} validation, {table['n_test_trials']} test). Every choice (history, "
        f"k, warning threshold) on validation trials; best by validation frame AP: **{table['best']}**. "
        f"Reference: `{ref}` (where the car is, not how it moves). Models learn the "
        f"{'pedestrian layer' if table.get('target') == 'pedestrians' else 'occupancy by anything'} "
        "(`kmeans_paper`: occupancy, the paper's recipe).\n\n"
    )
    rows = []
    for name, m in block["methods"].items():
        rows.append(
            [
                name,
                f"{m['history_s']:g}",
                str(m["k"]),
                f"{m['pedestrian_cell_auroc']:.3f}",
                f"{m['pedestrian_cell_ap']:.3f}",
                f"{m['frame_auroc']:.3f}",
                f"{m['frame_ap']:.3f}",
                f"{m['lead_time_s_mean']:.2f}",
                f"{m['lead_time_s_median']:.2f}",
                f"{m['warned_before_lidar_share']:.2f}",
                f"{m['false_warning_trial_share']:.2f}",
                f"{m['psi_avg']:.3f}",
                f"{m['fit_s_per_frame'] * 1e3:.3f}",
                f"{m['predict_s_per_frame'] * 1e3:.3f}",
            ]
        )
    text += markdown_table(
        [
            "Model",
            "history [s]",
            "k",
            "ped-cell AUROC",
            "ped-cell AP",
            "frame AUROC",
            "frame AP",
            "lead mean [s]",
            "lead median [s]",
            "warned before lidar",
            "false-warning trials",
            "psi avg",
            "fit [ms/frame]",
            "predict [ms/frame]",
        ],
        rows,
    )
    text += f"\n## Paired differences to `{ref}` over test trials (estimate [95% bootstrap interval])\n\n"
    prow = []
    for name, d in block["paired_vs_reference"].items():
        prow.append(
            [
                name,
                *[
                    f"{d[k][0]:+.3f} [{d[k][1]:+.3f}, {d[k][2]:+.3f}]"
                    for k in ("pedestrian_cell_ap", "frame_ap", "lead_time_s_mean")
                ],
            ]
        )
    text += markdown_table(["Model", "ped-cell AP", "frame AP", "mean lead [s]"], prow)
    text += "\n## Validation grid (selection)\n\n"
    grid = sorted(table["grid"], key=lambda r: (r["family"], r["history_s"], r["k"]))
    text += markdown_table(
        [
            "family",
            "history [s]",
            "k",
            "val frame AP",
            "val ped-cell AP",
            "val psi avg",
            "fit [ms/frame]",
            "predict [ms/frame]",
        ],
        [
            [
                r["family"],
                f"{r['history_s']:g}",
                str(r["k"]),
                f"{r['validation_frame_ap']:.3f}",
                f"{r['validation_pedestrian_cell_ap']:.3f}",
                f"{r['validation_psi_avg']:.3f}",
                f"{r['fit_s_per_frame'] * 1e3:.3f}",
                f"{r['predict_s_per_frame'] * 1e3:.3f}",
            ]
            for r in grid
        ],
    )
    return text


# --- command line -----------------------------------------------------------------------------


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce sensor-models``."""
    config = quick_config(args.seed) if args.quick else SensorModelsConfig(seed=args.seed)
    overrides: dict[str, Any] = {"scheduler": args.scheduler, "workers": args.workers, "target": args.target}
    if args.trials is not None:
        overrides["n_trials"] = args.trials
    if args.families is not None:
        overrides["families"] = tuple(args.families)
    config = replace(config, **overrides)  # its __post_init__ checks the values
    check_simulated_split(config.n_trials, config.train_fraction, config.validation_fraction, config.seed)
    check_scheduler(config.scheduler)
    table = run(config, args.out, progress=not args.no_progress)
    print(sensor_models_markdown(table))
    report_written(args.out)
    return 0


# --- choosing a sensor model on training clips (DUT) ----------------------------------------
