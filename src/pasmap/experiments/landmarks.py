"""Case 2 on JAAD: landmark maps from the camera car's actions (paper Section IV, Table II, Fig. 8).

``pasmap reproduce landmarks --jaad PATH [--test-jaad PATH] [--seed S] [--out DIR]``.

Protocol (docs/PROTOCOLS.md, "Case 2"): one sample per occluded ``ped``/``pedestrian`` box whose
pinhole position estimate lies in the 15-cell grid; its action is the camera car's action in that
frame; a multinomial logit ``p(action | position)`` is fitted on the training videos; the posterior over
cells uses a uniform prior; the score is the posterior mass at the (Gaussian, soft) ground truth.
Splits are by video. Two models are scored: the paper's linear logit, and an extended logit whose
feature map (polynomial degree, L2 strength, traffic context) is chosen by grouped cross-validation
inside the training videos only.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pasmap.datasets.jaad import BoxLabel, JaadDataset, VehicleAction, load_jaad
from pasmap.errors import PasmapError
from pasmap.landmarks import (
    CameraModel,
    LandmarkGrid,
    gaussian_cell_masses,
    hard_cell_masses,
    position_covariance,
    position_from_box,
    posterior_over_cells,
    posterior_scores,
    prior_scores,
)
from pasmap.sensor_models.logit import LogitDriverModel

__all__ = [
    "PAPER_TABLE2",
    "LandmarkConfig",
    "LandmarkSamples",
    "add_arguments",
    "extract_samples",
    "run_from_args",
    "run_landmarks",
]

#: Paper Table II: (uniform prior, our work, improvement ratio) per action.
PAPER_TABLE2: dict[str, tuple[float, float, float]] = {
    "moving_fast": (0.064, 0.002, -0.963),
    "moving_slow": (0.064, 0.027, -0.569),
    "accelerating": (0.064, 0.067, 0.049),
    "decelerating": (0.064, 0.080, 0.242),
    "stopped": (0.064, 0.257, 3.040),
}
ACTIONS: tuple[str, ...] = tuple(a.name.lower() for a in VehicleAction)
#: Traffic context columns (JAAD ``annotations_traffic``), all observable by the ego car.
CONTEXT_NAMES: tuple[str, ...] = (
    "ped_crossing",
    "ped_sign",
    "stop_sign",
    "traffic_light_red",
    "traffic_light_green",
    "off_street",
)
CONTEXT_MODES: tuple[str, ...] = ("none", "traffic", "traffic_interactions")
SELECTION_CRITERIA: tuple[str, ...] = ("macro_log_gain", "macro_ratio")


@dataclass(frozen=True)
class LandmarkConfig:
    """Everything that defines a Case 2 run (the defaults are the protocol's values).

    Attributes
    ----------
    seed : int
        First split seed; split ``k`` uses ``seed + k``.
    n_splits : int
        Random 20/80 video splits when there is no separate test set.
    train_fraction : float
        Fraction of videos used for training (paper: 20%).
    focal_px, pedestrian_height_m : float
        Pinhole camera assumptions (focal length [px] at 1920 px width; pedestrian height [m]).
    relative_sigma, isotropic_sigma_m : float
        Ground-truth Gaussian: ``relative_sigma^2 p p^T + isotropic_sigma_m^2 I``.
    x_edges_m, z_edges_m : tuple of float
        Grid edges [m].
    subcell_per_axis : int
        Sub-grid points per axis for the cell likelihood (5 -> 25 points per cell).
    labels : tuple of str
        Box labels that give samples.
    baseline_degree, baseline_C : int, float
        The paper's model: a linear logit (sklearn's default L2 strength on standardised features).
    candidate_degrees, candidate_C, candidate_context : tuple
        Search space of the extended model.
    cv_folds : int
        Grouped (by video) folds inside the training videos for model selection.
    selection_criterion : {"macro_log_gain", "macro_ratio"}
        What the CV maximises, averaged over actions: the mean log gain ``log(score / prior)`` (a
        proper scoring rule; the default) or Table II's improvement ratio of mean scores.
    """

    seed: int = 0
    n_splits: int = 5
    train_fraction: float = 0.2
    focal_px: float = 900.0
    pedestrian_height_m: float = 1.7
    relative_sigma: float = 0.1
    isotropic_sigma_m: float = 0.3
    x_edges_m: tuple[float, ...] = (-12.5, -7.5, -2.5, 2.5, 7.5, 12.5)
    z_edges_m: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0)
    subcell_per_axis: int = 5
    labels: tuple[str, ...] = ("ped", "pedestrian")
    baseline_degree: int = 1
    baseline_C: float = 1.0
    candidate_degrees: tuple[int, ...] = (1, 2, 3)
    candidate_C: tuple[float, ...] = (0.001, 0.01, 0.1, 1.0)
    candidate_context: tuple[str, ...] = CONTEXT_MODES
    cv_folds: int = 3
    selection_criterion: str = "macro_log_gain"

    def __post_init__(self) -> None:
        if self.n_splits < 1:
            raise PasmapError(f"n_splits must be at least 1, got {self.n_splits}")
        if not 0.0 < self.train_fraction < 1.0:
            raise PasmapError(f"train_fraction must be in (0, 1), got {self.train_fraction}")
        if self.cv_folds < 2:
            raise PasmapError(f"cv_folds must be at least 2, got {self.cv_folds}")
        if self.relative_sigma < 0 or self.isotropic_sigma_m <= 0:
            raise PasmapError("relative_sigma must be >= 0 and isotropic_sigma_m > 0")
        unknown = set(self.labels) - {"ped", "pedestrian", "people"}
        if unknown or not self.labels:
            raise PasmapError(f"labels must be among ped, pedestrian, people; got {self.labels}")
        bad = set(self.candidate_context) - set(CONTEXT_MODES)
        if bad or not self.candidate_context:
            raise PasmapError(f"candidate_context must be among {CONTEXT_MODES}; got {bad}")
        if not self.candidate_degrees or min(self.candidate_degrees) < 1:
            raise PasmapError("candidate_degrees must be positive integers")
        if not self.candidate_C or min(self.candidate_C) <= 0:
            raise PasmapError("candidate_C must be positive")
        if self.selection_criterion not in SELECTION_CRITERIA:
            raise PasmapError(
                f"selection_criterion must be one of {SELECTION_CRITERIA}, got "
                f"{self.selection_criterion!r}"
            )
        self.camera()  # checks the camera values
        self.grid()  # checks the edges

    def camera(self) -> CameraModel:
        """The pinhole camera model."""
        return CameraModel(focal_px=self.focal_px, pedestrian_height_m=self.pedestrian_height_m)

    def grid(self) -> LandmarkGrid:
        """The grid over the occluded region."""
        return LandmarkGrid(x_edges_m=self.x_edges_m, z_edges_m=self.z_edges_m)


@dataclass(frozen=True, eq=False)
class LandmarkSamples:
    """One row per occluded pedestrian box inside the grid.

    Attributes
    ----------
    video_ids : tuple of str
        Ids of the source videos; ``video`` indexes into it.
    video, frame, action : ndarray of int, shape (n,)
    xz_m : ndarray of shape (n, 2)
        Position estimates [m].
    context : ndarray of shape (n, len(CONTEXT_NAMES))
        Traffic context of the frame (0/1).
    soft_truth, hard_truth : ndarray of shape (n, n_cells)
        Gaussian cell masses of the estimate, and the one-hot cell holding it.
    """

    video_ids: tuple[str, ...]
    video: NDArray[np.int64]
    frame: NDArray[np.int64]
    action: NDArray[np.int64]
    xz_m: NDArray[np.float64]
    context: NDArray[np.float64]
    soft_truth: NDArray[np.float64]
    hard_truth: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.video.shape[0])

    def subset(self, mask: NDArray[np.bool_]) -> LandmarkSamples:
        """Rows where ``mask`` holds."""
        return LandmarkSamples(
            self.video_ids,
            self.video[mask],
            self.frame[mask],
            self.action[mask],
            self.xz_m[mask],
            self.context[mask],
            self.soft_truth[mask],
            self.hard_truth[mask],
        )


def extract_samples(dataset: JaadDataset, config: LandmarkConfig) -> LandmarkSamples:
    """Samples of the protocol from a loaded dataset (see module docstring)."""
    grid, camera = config.grid(), config.camera()
    wanted = np.array([BoxLabel[name.upper()].value for name in config.labels])
    parts = []
    for index, video in enumerate(dataset.videos):
        boxes = video.boxes
        keep = boxes.occluded & np.isin(boxes.label, wanted)
        if not keep.any():
            continue
        xz = position_from_box(boxes.ltrb_px[keep], video.width_px, camera)
        frame = boxes.frame[keep].astype(np.int64)
        inside = grid.contains(xz)
        xz, frame = xz[inside], frame[inside]
        context = np.stack(
            [
                video.ped_crossing[frame],
                video.ped_sign[frame],
                video.stop_sign[frame],
                video.traffic_light[frame] == 1,
                video.traffic_light[frame] == 2,
                np.full(frame.shape, video.road_type != "street"),
            ],
            axis=1,
        ).astype(float)
        parts.append((np.full(frame.shape, index), frame, video.action[frame], xz, context))
    if not parts:
        raise PasmapError(
            f"{dataset.source}: no occluded {'/'.join(config.labels)} box in the grid"
        )
    cols = list(zip(*parts, strict=True))
    xz_m = np.concatenate(cols[3])
    cov = position_covariance(xz_m, config.relative_sigma, config.isotropic_sigma_m)
    return LandmarkSamples(
        video_ids=dataset.video_ids,
        video=np.concatenate(cols[0]).astype(np.int64),
        frame=np.concatenate(cols[1]),
        action=np.concatenate(cols[2]).astype(np.int64),
        xz_m=xz_m,
        context=np.concatenate(cols[4]),
        soft_truth=gaussian_cell_masses(xz_m, cov, grid),
        hard_truth=hard_cell_masses(xz_m, grid),
    )


# --------------------------------------------------------------------------------------------------
# Models and scores.


@dataclass(frozen=True)
class _ModelSpec:
    degree: int
    C: float
    context: str

    def build(self) -> LogitDriverModel:
        return LogitDriverModel(
            degree=self.degree,
            C=self.C,
            context_interactions=self.context == "traffic_interactions",
            classes=tuple(range(len(ACTIONS))),
        )

    def design(self, samples: LandmarkSamples) -> NDArray[np.float64]:
        if self.context == "none":
            return samples.xz_m
        return np.hstack([samples.xz_m, samples.context])


def _likelihood_at_truth_cells(
    model: LogitDriverModel, spec: _ModelSpec, samples: LandmarkSamples, config: LandmarkConfig
) -> NDArray[np.float64]:
    """``p(a_i | c, context_i)`` for every sample i and cell c, shape (n, n_cells)."""
    grid = config.grid()
    points = grid.subcell_points_m(config.subcell_per_axis).reshape(-1, 2)
    per_cell = points.shape[0] // grid.n_cells
    if spec.context == "none":
        contexts = np.zeros((1, 0))
        which = np.zeros(len(samples), dtype=np.int64)
    else:
        contexts, which = np.unique(samples.context, axis=0, return_inverse=True)
        which = which.ravel()
    tables = []
    for row in contexts:
        design = np.hstack([points, np.repeat(row[None, :], points.shape[0], axis=0)])
        proba = model.predict_proba(design)
        tables.append(proba.reshape(grid.n_cells, per_cell, -1).mean(axis=1))
    table = np.asarray(tables)  # (n_contexts, n_cells, n_actions)
    return table[which, :, samples.action]


@dataclass(frozen=True, eq=False)
class _Scores:
    action: NDArray[np.int64]
    soft: NDArray[np.float64]
    soft_prior: NDArray[np.float64]
    hard: NDArray[np.float64]
    hard_prior: NDArray[np.float64]


def _score(
    model: LogitDriverModel, spec: _ModelSpec, samples: LandmarkSamples, config: LandmarkConfig
) -> _Scores:
    posterior = posterior_over_cells(_likelihood_at_truth_cells(model, spec, samples, config))
    soft_w, hard_w = samples.soft_truth, samples.hard_truth
    return _Scores(
        action=samples.action,
        soft=posterior_scores(posterior, soft_w),
        soft_prior=prior_scores(soft_w),
        hard=posterior_scores(posterior, hard_w),
        hard_prior=prior_scores(hard_w),
    )


def _macro_log_gain(scores: _Scores) -> float:
    gain = np.log(scores.soft / scores.soft_prior)
    per_action = [gain[scores.action == a].mean() for a in np.unique(scores.action)]
    return float(np.mean(per_action))


def _macro_ratio(scores: _Scores) -> float:
    ratios = []
    for a in np.unique(scores.action):
        m = scores.action == a
        prior = scores.soft_prior[m].mean()
        ratios.append((scores.soft[m].mean() - prior) / prior)
    return float(np.mean(ratios))


def _select(train: LandmarkSamples, config: LandmarkConfig) -> tuple[_ModelSpec, list[dict]]:
    """Grouped CV inside the training videos; the criterion is averaged over actions."""
    criterion = _macro_log_gain if config.selection_criterion == "macro_log_gain" else _macro_ratio
    from sklearn.model_selection import GroupKFold

    specs = [
        _ModelSpec(d, c, ctx)
        for ctx in config.candidate_context
        for d in config.candidate_degrees
        for c in config.candidate_C
    ]
    n_groups = np.unique(train.video).size
    folds = min(config.cv_folds, n_groups)
    if folds < 2:
        raise PasmapError("model selection needs at least two training videos with samples")
    splitter = GroupKFold(n_splits=folds)
    splits = list(splitter.split(train.xz_m, train.action, groups=train.video))
    table = []
    for spec in specs:
        values = []
        for fit_rows, val_rows in splits:
            fit, val = _take(train, fit_rows), _take(train, val_rows)
            if np.unique(fit.action).size < 2:
                continue
            model = spec.build().fit(spec.design(fit), fit.action)
            values.append(criterion(_score(model, spec, val, config)))
        table.append({**asdict(spec), f"cv_{config.selection_criterion}": float(np.mean(values))})
    key = f"cv_{config.selection_criterion}"
    best = max(range(len(specs)), key=lambda i: (table[i][key], -i))
    return specs[best], table


def _take(samples: LandmarkSamples, rows: NDArray[np.int64]) -> LandmarkSamples:
    mask = np.zeros(len(samples), dtype=bool)
    mask[rows] = True
    return samples.subset(mask)


def _oracle(test: LandmarkSamples, config: LandmarkConfig) -> _Scores:
    """An upper bound: the posterior from the test set's own empirical ``p(a | cell)``."""
    grid = config.grid()
    cells = grid.cell_of(test.xz_m)
    counts = np.zeros((len(ACTIONS), grid.n_cells))
    np.add.at(counts, (test.action, cells), 1.0)
    totals = counts.sum(axis=0)
    p_a_c = counts / np.where(totals > 0, totals, 1.0)
    posterior = posterior_over_cells(p_a_c[test.action])
    soft_w, hard_w = test.soft_truth, test.hard_truth
    return _Scores(
        test.action,
        posterior_scores(posterior, soft_w),
        prior_scores(soft_w),
        posterior_scores(posterior, hard_w),
        prior_scores(hard_w),
    )


def _point_mass_range(test: LandmarkSamples) -> dict:
    """Per action, the scores of a posterior that puts all its mass on one cell: the least and the
    most populated cell (soft ground truth). Any posterior's mean score lies between the two."""
    out = {}
    for code, name in enumerate(ACTIONS):
        m = test.action == code
        share = (
            test.soft_truth[m].mean(axis=0)
            if m.any()
            else np.full(test.soft_truth.shape[1], np.nan)
        )
        out[name] = {"min_cell": float(share.min()), "max_cell": float(share.max())}
    return out


def _summary(scores: _Scores, *, hard: bool) -> dict:
    ours = scores.hard if hard else scores.soft
    prior = scores.hard_prior if hard else scores.soft_prior
    actions: dict[str, dict[str, float | None]] = {}
    for code, name in enumerate(ACTIONS):
        m = scores.action == code
        if not m.any():
            actions[name] = {
                "uniform_prior": None,
                "people_as_sensors": None,
                "improvement_ratio": None,
                "n_test_samples": 0,
            }
            continue
        u, o = float(prior[m].mean()), float(ours[m].mean())
        actions[name] = {
            "uniform_prior": u,
            "people_as_sensors": o,
            "improvement_ratio": (o - u) / u,
            "n_test_samples": int(m.sum()),
        }
    with np.errstate(divide="ignore"):
        gain = np.log(ours / prior)
    overall = {
        "uniform_prior": float(prior.mean()),
        "people_as_sensors": float(ours.mean()),
        "log_gain_nats": float(gain.mean()),
    }
    return {"actions": actions, "overall": overall}


def _mean_of(summaries: list[dict]) -> dict:
    """Average the numbers of several split summaries (counts: the mean, rounded)."""
    out: dict = {"actions": {}, "overall": {}}
    for name in ACTIONS:
        rows = [s["actions"][name] for s in summaries]
        entry = {}
        for key in ("uniform_prior", "people_as_sensors", "improvement_ratio"):
            values = [r[key] for r in rows if r[key] is not None]
            entry[key] = float(np.mean(values)) if values else None
            if len(values) > 1:
                entry[key + "_std"] = float(np.std(values, ddof=1))
        entry["n_test_samples"] = int(round(np.mean([r["n_test_samples"] for r in rows])))
        out["actions"][name] = entry
    for key in ("uniform_prior", "people_as_sensors", "log_gain_nats"):
        values = [s["overall"][key] for s in summaries]
        out["overall"][key] = float(np.mean(values))
        if len(values) > 1:
            out["overall"][key + "_std"] = float(np.std(values, ddof=1))
    return out


# --------------------------------------------------------------------------------------------------
# Runner.


@dataclass(frozen=True, eq=False)
class _SplitResult:
    seed: int
    train: LandmarkSamples
    test: LandmarkSamples
    baseline: LogitDriverModel
    extended: LogitDriverModel
    extended_spec: _ModelSpec
    cv_table: list[dict]
    scores: dict[str, _Scores]


def _run_split(
    train: LandmarkSamples, test: LandmarkSamples, config: LandmarkConfig, seed: int
) -> _SplitResult:
    if np.unique(train.action).size < 2:
        raise PasmapError("the training videos hold fewer than two different actions")
    base_spec = _ModelSpec(config.baseline_degree, config.baseline_C, "none")
    baseline = base_spec.build().set_params(random_state=seed)
    baseline.fit(base_spec.design(train), train.action)
    spec, table = _select(train, config)
    extended = spec.build().set_params(random_state=seed).fit(spec.design(train), train.action)
    return _SplitResult(
        seed=seed,
        train=train,
        test=test,
        baseline=baseline,
        extended=extended,
        extended_spec=spec,
        cv_table=table,
        scores={
            "paper_linear": _score(baseline, base_spec, test, config),
            "extended": _score(extended, spec, test, config),
            "oracle": _oracle(test, config),
        },
    )


def _video_split(samples: LandmarkSamples, n_videos: int, fraction: float, seed: int):
    rng = np.random.default_rng(seed)
    order = rng.permutation(n_videos)
    n_train = max(1, int(round(fraction * n_videos)))
    if n_train >= n_videos:
        raise PasmapError("need at least two videos to split into train and test")
    train_videos = np.sort(order[:n_train])
    is_train = np.isin(samples.video, train_videos)
    return samples.subset(is_train), samples.subset(~is_train), n_train, n_videos - n_train


def run_landmarks(
    train_data: JaadDataset,
    config: LandmarkConfig,
    out_dir: Path,
    test_data: JaadDataset | None = None,
    *,
    progress: bool = True,
) -> dict:
    """Run Case 2 and write ``table2.json``, ``table2.md``, ``config.json`` and the figures.

    Returns
    -------
    dict
        The content of ``table2.json``.
    """
    from threadpoolctl import threadpool_limits

    # Small dense problems: one BLAS thread is ~10x faster than several contending ones.
    with threadpool_limits(limits=1):
        return _run_landmarks(train_data, config, out_dir, test_data, progress=progress)


def _run_landmarks(
    train_data: JaadDataset,
    config: LandmarkConfig,
    out_dir: Path,
    test_data: JaadDataset | None,
    *,
    progress: bool,
) -> dict:
    from tqdm import tqdm

    samples = extract_samples(train_data, config)
    results: list[_SplitResult] = []
    counts = []
    if test_data is not None:
        shared = sorted(set(train_data.video_ids) & set(test_data.video_ids))
        if shared:
            raise PasmapError(
                f"{test_data.source}: {len(shared)} test videos are also training videos "
                f"({', '.join(shared[:3])}{' ...' if len(shared) > 3 else ''}); scores would be in-sample"
            )
        test = extract_samples(test_data, config)
        runs = [(samples, test, len(train_data), len(test_data), config.seed)]
    else:
        runs = []
        for k in range(config.n_splits):
            train, test, n_tr, n_te = _video_split(
                samples, len(train_data), config.train_fraction, config.seed + k
            )
            runs.append((train, test, n_tr, n_te, config.seed + k))
    for train, test, n_tr, n_te, seed in tqdm(
        runs, desc="landmark splits", unit="split", disable=not progress, file=sys.stderr
    ):
        if len(test) == 0:
            raise PasmapError("the test videos hold no sample")
        results.append(_run_split(train, test, config, seed))
        counts.append((len(train), len(test), n_tr, n_te))

    table = _tables(results, counts, config, separate_test=test_data is not None)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "table2.json").write_text(json.dumps(table, indent=2) + "\n")
    (out_dir / "table2.md").write_text(_markdown(table))
    (out_dir / "config.json").write_text(
        json.dumps(_config_record(config, train_data, test_data), indent=2) + "\n"
    )
    from pasmap.experiments import landmark_plots

    landmark_plots.draw_all(results[0], config, out_dir)
    return table


def _tables(
    results: list[_SplitResult], counts: list, config: LandmarkConfig, *, separate_test: bool
) -> dict:
    per_split = []
    for result, (n_tr, n_te, v_tr, v_te) in zip(results, counts, strict=True):
        entry: dict[str, Any] = {"seed": result.seed}
        for key, scores in result.scores.items():
            entry[key] = {"soft": _summary(scores, hard=False), "hard": _summary(scores, hard=True)}
        entry["point_mass_range"] = _point_mass_range(result.test)
        entry["extended_model"] = asdict(result.extended_spec)
        entry["cv_table"] = result.cv_table
        entry.update(
            n_train_samples=n_tr, n_test_samples=n_te, n_train_videos=v_tr, n_test_videos=v_te
        )
        per_split.append(entry)

    def mean(key: str, kind: str) -> dict:
        return _mean_of([s[key][kind] for s in per_split])

    base_soft, base_hard = mean("paper_linear", "soft"), mean("paper_linear", "hard")
    table: dict = {
        "actions": base_soft["actions"],
        "overall": base_soft["overall"],
        "hard": base_hard,
        "extended": {
            **mean("extended", "soft"),
            "hard": mean("extended", "hard"),
            "selected_models": [s["extended_model"] for s in per_split],
        },
        "oracle_uniform_prior": {**mean("oracle", "soft"), "hard": mean("oracle", "hard")},
        "point_mass_range": {
            name: {
                key: float(np.mean([s["point_mass_range"][name][key] for s in per_split]))
                for key in ("min_cell", "max_cell")
            }
            for name in ACTIONS
        },
        "paper": {
            name: dict(
                zip(("uniform_prior", "people_as_sensors", "improvement_ratio"), v, strict=True)
            )
            for name, v in PAPER_TABLE2.items()
        },
        "n_train_samples": int(round(np.mean([c[0] for c in counts]))),
        "n_test_samples": int(round(np.mean([c[1] for c in counts]))),
        "n_train_videos": int(round(np.mean([c[2] for c in counts]))),
        "n_test_videos": int(round(np.mean([c[3] for c in counts]))),
        "seed": config.seed,
        "n_splits": len(results),
        "selection_criterion": config.selection_criterion,
        "evaluation": "separate test set"
        if separate_test
        else (
            f"{len(results)} random {config.train_fraction:.0%}/{1 - config.train_fraction:.0%} "
            "video splits, numbers are means over splits"
        ),
        "splits": per_split,
    }
    return table


def _fmt(value: float | None, digits: int = 3) -> str:
    if value is None:
        return "n/a"
    text = f"{value:.{digits}f}"
    return text.replace("-", "\u2212") if text.startswith("-") else text


def _markdown(table: dict) -> str:
    ext, orc = table["extended"], table["oracle_uniform_prior"]
    lines = [
        "# Table II: probability of the pedestrian at its ground-truth location, per action",
        "",
        f"Evaluation: {table['evaluation']}; {table['n_train_videos']} training and "
        f"{table['n_test_videos']} test videos, {table['n_train_samples']} training and "
        f"{table['n_test_samples']} test samples per split (seed {table['seed']}).",
        "Soft ground truth (Gaussian cell masses). 'Linear' is the paper's model (linear logit in X, Z);",
        "'extended' is chosen by grouped CV inside the training videos; 'oracle' is the test set's own",
        "empirical p(a | cell) under the same uniform prior (an upper bound for any p(a | cell) model).",
        "",
        "| Action | Paper prior | Paper ours | Paper ratio | Prior | Linear | Ratio | Extended | Ratio | Oracle | Ratio | n test |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in ACTIONS:
        p = table["paper"][name]
        a, e, o = table["actions"][name], ext["actions"][name], orc["actions"][name]
        lines.append(
            f"| {name.replace('_', ' ').capitalize()} | {_fmt(p['uniform_prior'])} | "
            f"{_fmt(p['people_as_sensors'])} | {_fmt(p['improvement_ratio'])} | "
            f"{_fmt(a['uniform_prior'])} | {_fmt(a['people_as_sensors'])} | "
            f"{_fmt(a['improvement_ratio'])} | {_fmt(e['people_as_sensors'])} | "
            f"{_fmt(e['improvement_ratio'])} | {_fmt(o['people_as_sensors'])} | "
            f"{_fmt(o['improvement_ratio'])} | {a['n_test_samples']} |"
        )
    lines += [
        "",
        "| Overall | Prior | Linear | Log gain [nats] | Extended | Log gain [nats] |",
        "|---|---|---|---|---|---|",
        f"| soft | {_fmt(table['overall']['uniform_prior'])} | "
        f"{_fmt(table['overall']['people_as_sensors'])} | {_fmt(table['overall']['log_gain_nats'], 4)} | "
        f"{_fmt(ext['overall']['people_as_sensors'])} | {_fmt(ext['overall']['log_gain_nats'], 4)} |",
        f"| hard | {_fmt(table['hard']['overall']['uniform_prior'])} | "
        f"{_fmt(table['hard']['overall']['people_as_sensors'])} | "
        f"{_fmt(table['hard']['overall']['log_gain_nats'], 4)} | "
        f"{_fmt(ext['hard']['overall']['people_as_sensors'])} | "
        f"{_fmt(ext['hard']['overall']['log_gain_nats'], 4)} |",
        "",
        "Hard ground truth (one-hot cell, prior exactly 1/15), improvement ratios:",
        "",
        "| Action | Linear | Extended | Oracle |",
        "|---|---|---|---|",
    ]
    for name in ACTIONS:
        lines.append(
            f"| {name.replace('_', ' ').capitalize()} | "
            f"{_fmt(table['hard']['actions'][name]['improvement_ratio'])} | "
            f"{_fmt(ext['hard']['actions'][name]['improvement_ratio'])} | "
            f"{_fmt(orc['hard']['actions'][name]['improvement_ratio'])} |"
        )
    lines += [
        "",
        "Range of any posterior's score: all mass on the least / the most populated cell (soft):",
        "",
        "| Action | Paper ours | Least cell | Most cell |",
        "|---|---|---|---|",
    ]
    for name in ACTIONS:
        rng = table["point_mass_range"][name]
        lines.append(
            f"| {name.replace('_', ' ').capitalize()} | "
            f"{_fmt(table['paper'][name]['people_as_sensors'])} | {_fmt(rng['min_cell'])} | "
            f"{_fmt(rng['max_cell'])} |"
        )
    models = ", ".join(
        f"degree {m['degree']}, C={m['C']:g}, context {m['context']}"
        for m in ext["selected_models"]
    )
    lines += [
        "",
        f"Extended models selected per split ({table['selection_criterion']}): {models}.",
        "",
    ]
    return "\n".join(lines)


def _config_record(config: LandmarkConfig, train: JaadDataset, test: JaadDataset | None) -> dict:
    record = asdict(config)
    record["jaad"] = train.source
    record["test_jaad"] = test.source if test is not None else None
    record["context_names"] = list(CONTEXT_NAMES)
    record["actions"] = list(ACTIONS)
    return record


# --------------------------------------------------------------------------------------------------
# CLI.


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pasmap reproduce landmarks``."""
    parser.add_argument("--jaad", required=True, type=Path, help="JAAD annotation zip or folder")
    parser.add_argument(
        "--test-jaad",
        type=Path,
        default=None,
        help="a second JAAD zip/folder to test on (then --jaad is used whole for training)",
    )
    parser.add_argument("--seed", type=int, default=0, help="first split seed (default 0)")
    parser.add_argument(
        "--n-splits",
        type=int,
        default=5,
        help="random video splits without --test-jaad (default 5)",
    )
    parser.add_argument(
        "--train-fraction",
        type=float,
        default=0.2,
        help="fraction of videos used for training without --test-jaad (default 0.2, the paper's)",
    )
    parser.add_argument("--out", type=Path, default=Path("results/landmarks"), help="output folder")
    parser.add_argument(
        "--cache-dir",
        type=Path,
        default=None,
        help="cache for parsed annotations (default: $XDG_CACHE_HOME/pasmap)",
    )
    parser.add_argument(
        "--selection",
        choices=SELECTION_CRITERIA,
        default="macro_log_gain",
        help="CV criterion of the extended model (default: macro_log_gain)",
    )
    parser.add_argument("--no-cache", action="store_true", help="do not read or write a cache")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run_from_args(args: argparse.Namespace) -> int:
    """Entry point of ``pasmap reproduce landmarks``."""
    config = LandmarkConfig(
        seed=args.seed,
        n_splits=args.n_splits,
        train_fraction=args.train_fraction,
        selection_criterion=args.selection,
    )
    load = {"cache": not args.no_cache, "cache_dir": args.cache_dir, "progress": not args.quiet}
    train = load_jaad(args.jaad, **load)
    test = load_jaad(args.test_jaad, **load) if args.test_jaad is not None else None
    table = run_landmarks(train, config, Path(args.out), test, progress=not args.quiet)
    print(_markdown(table))
    print(f"wrote {Path(args.out) / 'table2.json'}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - convenience
    parser = argparse.ArgumentParser(prog="pasmap reproduce landmarks")
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))
