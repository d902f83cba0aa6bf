"""Case 2 models and scores: the logit driver models, their posteriors, the scores and summaries.

The paper's model is a linear logit ``p(action | X, Z)``; the extended model's feature map is chosen
by cross-validation grouped by video inside the training videos only. The posterior over cells uses
the uniform prior; a sample's score is the posterior mass at its ground truth.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.errors import PasmapError
from pasmap.experiments.landmarks.config import LandmarkConfig, LandmarkSamples
from pasmap.experiments.landmarks.results import ACTIONS, FigureData, Scores
from pasmap.landmarks import (
    cell_likelihoods,
    posterior_over_cells,
    posterior_scores,
    prior_scores,
)
from pasmap.sensor_models.logit import LogitDriverModel

__all__ = [
    "ModelSpec",
    "SplitResult",
    "empirical_reference",
    "figure_data",
    "mean_of",
    "point_mass_range",
    "run_split",
    "score",
    "select_model",
    "summarise",
]


@dataclass(frozen=True)
class ModelSpec:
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
    model: LogitDriverModel, spec: ModelSpec, samples: LandmarkSamples, config: LandmarkConfig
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


def score(model: LogitDriverModel, spec: ModelSpec, samples: LandmarkSamples, config: LandmarkConfig) -> Scores:
    posterior = posterior_over_cells(_likelihood_at_truth_cells(model, spec, samples, config))
    soft_w, hard_w = samples.soft_truth, samples.hard_truth
    return Scores(
        action=samples.action,
        soft=posterior_scores(posterior, soft_w),
        soft_prior=prior_scores(soft_w),
        hard=posterior_scores(posterior, hard_w),
        hard_prior=prior_scores(hard_w),
    )


def _macro_log_gain(scores: Scores) -> float:
    gain = np.log(scores.soft / scores.soft_prior)
    per_action = [gain[scores.action == a].mean() for a in np.unique(scores.action)]
    return float(np.mean(per_action))


def _macro_ratio(scores: Scores) -> float:
    ratios = []
    for a in np.unique(scores.action):
        m = scores.action == a
        prior = scores.soft_prior[m].mean()
        ratios.append((scores.soft[m].mean() - prior) / prior)
    return float(np.mean(ratios))


def select_model(train: LandmarkSamples, config: LandmarkConfig) -> tuple[ModelSpec, list[dict]]:
    """Grouped CV inside the training videos; the criterion is averaged over actions."""
    criterion = _macro_log_gain if config.selection_criterion == "macro_log_gain" else _macro_ratio
    from sklearn.model_selection import GroupKFold

    specs = [
        ModelSpec(d, c, ctx)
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
            values.append(criterion(score(model, spec, val, config)))
        table.append({**asdict(spec), f"cv_{config.selection_criterion}": float(np.mean(values))})
    key = f"cv_{config.selection_criterion}"
    best = max(range(len(specs)), key=lambda i: (table[i][key], -i))
    return specs[best], table


def _take(samples: LandmarkSamples, rows: NDArray[np.int64]) -> LandmarkSamples:
    mask = np.zeros(len(samples), dtype=bool)
    mask[rows] = True
    return samples.subset(mask)


def empirical_reference(test: LandmarkSamples, config: LandmarkConfig) -> Scores:
    """A reference, not a bound: the posterior from the test set's own empirical ``p(a | cell)``.

    It uses the test labels, so no trained model should be expected to reach it, but it is not an
    upper bound: a posterior that puts all its mass on the most populated cell can score higher
    (see :func:`point_mass_range`).
    """
    grid = config.grid()
    cells = grid.cell_of(test.xz_m)
    counts = np.zeros((len(ACTIONS), grid.n_cells))
    np.add.at(counts, (test.action, cells), 1.0)
    totals = counts.sum(axis=0)
    p_a_c = counts / np.where(totals > 0, totals, 1.0)
    posterior = posterior_over_cells(p_a_c[test.action])
    soft_w, hard_w = test.soft_truth, test.hard_truth
    return Scores(
        test.action,
        posterior_scores(posterior, soft_w),
        prior_scores(soft_w),
        posterior_scores(posterior, hard_w),
        prior_scores(hard_w),
    )


def point_mass_range(test: LandmarkSamples, *, hard: bool = False) -> dict:
    """Per action, the bound on any posterior that depends on the action alone.

    For one action a posterior ``q`` over cells scores ``sum_c q_c m_c`` on average, where ``m_c``
    is the mean ground-truth mass of the action's test samples in cell ``c``; this lies between
    ``min_c m_c`` and ``max_c m_c`` (all mass on the least / the most populated cell), whatever
    ``q`` is. Posteriors that also see the traffic context are not bound by it.

    Returns
    -------
    dict
        ``{action: {"min_cell": float, "max_cell": float}}`` (NaN for an action with no sample).
    """
    truth = test.hard_truth if hard else test.soft_truth
    out = {}
    for code, name in enumerate(ACTIONS):
        m = test.action == code
        share = truth[m].mean(axis=0) if m.any() else np.full(truth.shape[1], np.nan)
        out[name] = {"min_cell": float(share.min()), "max_cell": float(share.max())}
    return out


def summarise(scores: Scores, *, hard: bool) -> dict:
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


def mean_of(summaries: list[dict]) -> dict:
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


@dataclass(frozen=True, eq=False)
class SplitResult:
    seed: int
    train: LandmarkSamples
    test: LandmarkSamples
    baseline: LogitDriverModel
    extended: LogitDriverModel
    extended_spec: ModelSpec
    cv_table: list[dict]
    scores: dict[str, Scores]


def run_split(train: LandmarkSamples, test: LandmarkSamples, config: LandmarkConfig, seed: int) -> SplitResult:
    if np.unique(train.action).size < 2:
        raise PasmapError("the training videos hold fewer than two different actions")
    base_spec = ModelSpec(config.baseline_degree, config.baseline_C, "none")
    baseline = base_spec.build().set_params(random_state=seed)
    baseline.fit(base_spec.design(train), train.action)
    spec, table = select_model(train, config)
    extended = spec.build().set_params(random_state=seed).fit(spec.design(train), train.action)
    return SplitResult(
        seed=seed,
        train=train,
        test=test,
        baseline=baseline,
        extended=extended,
        extended_spec=spec,
        cv_table=table,
        scores={
            "paper_linear": score(baseline, base_spec, test, config),
            "extended": score(extended, spec, test, config),
            "empirical_reference": empirical_reference(test, config),
        },
    )


def _posterior_for(
    model: LogitDriverModel,
    context_row: NDArray[np.float64] | None,
    action: int,
    config: LandmarkConfig,
) -> NDArray[np.float64]:
    """``p(cell | action[, context])`` under the uniform prior, shape (n_cells,)."""

    def proba(points: NDArray[np.float64]) -> NDArray[np.float64]:
        if context_row is None:
            return model.predict_proba(points)
        return model.predict_proba(np.hstack([points, np.repeat(context_row[None], len(points), 0)]))

    lik = cell_likelihoods(proba, config.grid(), config.subcell_per_axis)
    return posterior_over_cells(lik[:, action])


def figure_data(result: SplitResult, config: LandmarkConfig, note: str = "") -> FigureData:
    """The posteriors the figures draw, from one split's models (``note``: the data and split, for the titles).

    Fig. 8: a stopped camera car; the example pedestrian is the stopped test sample whose linear
    model score is the median (a typical case), and the extended model sees that sample's traffic
    context. Per action: no traffic context in view.
    """
    grid = config.grid()
    test = result.test
    stopped = ACTIONS.index("stopped")
    rows = np.flatnonzero(test.action == stopped)
    example_xz, example_ctx = None, None
    if rows.size:
        scores = result.scores["paper_linear"].soft[rows]
        pick = rows[np.argsort(scores, kind="stable")[rows.size // 2]]
        example_xz, example_ctx = test.xz_m[pick], test.context[pick]
    with_context = result.extended_spec.context != "none"
    ext_ctx = None
    if with_context:
        ext_ctx = example_ctx if example_ctx is not None else np.zeros(test.context.shape[1])
    no_context = np.zeros(test.context.shape[1]) if with_context else None
    return FigureData(
        x_edges_m=tuple(grid.x_edges_m),
        z_edges_m=tuple(grid.z_edges_m),
        stopped={
            "uniform prior": np.full(grid.n_cells, 1.0 / grid.n_cells),
            "people as sensors: linear logit (paper)": _posterior_for(result.baseline, None, stopped, config),
            "extended logit (CV-selected)": _posterior_for(result.extended, ext_ctx, stopped, config),
        },
        example_xz_m=example_xz,
        by_action=tuple(
            (
                name,
                _posterior_for(result.baseline, None, code, config),
                _posterior_for(result.extended, no_context, code, config),
            )
            for code, name in enumerate(ACTIONS)
        ),
        samples=config.samples,
        note=note,
    )
