"""``pasmap reproduce sensor-models``: simulate, split, map, sweep the grid, choose, refit, score, write.

The grid is fitted on the training trials and scored on the validation trials as engine tasks
(:func:`pasmap.experiments.engine.run_tasks`); each family keeps its best configuration by
validation frame AP; warning thresholds are fixed on out-of-fold scores of the training and
validation trials (:mod:`~pasmap.experiments.sensor_models.thresholds`, models refitted per fold,
also engine tasks), and only then are the test trials mapped and scored, once.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.evaluation.out_of_fold import calibration_block
from pasmap.experiments.engine import chunked, run_tasks
from pasmap.experiments.io import ensure_out_dir, write_json
from pasmap.experiments.sensor_models.config import REFERENCE, SensorModelsConfig
from pasmap.experiments.sensor_models.fitting import (
    SweepShared,
    ValidationResult,
    fit_spec,
    select_per_family,
    validate,
)
from pasmap.experiments.sensor_models.report import method_summary, results_table, sensor_models_markdown
from pasmap.experiments.sensor_models.thresholds import OutOfFoldShared, out_of_fold_thresholds
from pasmap.experiments.sensor_models.trials import ScoringShared, map_chunk, score_chunk, thinned, trial_data
from pasmap.sim import StudyConfig, simulate_study
from pasmap.splits import split_by_trial
from pasmap.variants import FAMILIES, PAPER, ModelSpec

__all__ = ["run"]


def run(config: SensorModelsConfig, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run the comparison and write ``sensor_models.json``/``.md`` and the figures.

    Parameters
    ----------
    config : SensorModelsConfig
        Every parameter of the study.
    out_dir : Path
        Results folder (created when missing).
    progress : bool
        Show progress bars on stderr.

    Returns
    -------
    dict
        The result table (the content of ``sensor_models.json``).
    """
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
            map_chunk, chunked(fit_episodes, config.test_chunk), config.mapping, desc="mapping train/val", **engine
        )
        for f in chunk
    ]
    n_train = len(split["train"])
    pool = [trial_data(f) for f in frames]  # every valid step: the out-of-fold thresholds score them all
    shared = SweepShared(
        train=[thinned(t, config.fit_stride) for t in pool[:n_train]],
        validation=pool[n_train:],
        mapping=config.mapping,
        n_window_samples=config.n_window_samples,
        threshold=config.threshold,
        target=config.target,
    )
    del frames
    timings["simulate_and_map_s"] = time.perf_counter() - t
    t = time.perf_counter()
    validation = run_tasks(validate, config.grid(), shared, desc="sensor-model sweep", **engine)  # type: ignore[arg-type]
    timings["sweep_s"] = time.perf_counter() - t
    chosen, grid_table = select_per_family(validation)
    paper = ModelSpec(PAPER, 0.5, 10, config.seed)
    with threadpool_limits(limits=1):  # as in the tasks: same sums, no oversubscribed cores
        paper_val = validate(paper, shared)
    val_by_name: dict[str, ValidationResult] = {
        f: next(r for r in validation if r.spec == s) for f, s in chosen.items()
    }
    val_by_name[PAPER] = paper_val
    chosen[PAPER] = paper
    best = max((f for f in chosen if f not in (REFERENCE, PAPER)), key=lambda f: val_by_name[f].frame_ap)

    methods = [REFERENCE, *[f for f in FAMILIES if f != REFERENCE and f in chosen], PAPER]
    # Warning thresholds on out-of-fold scores of the training and validation trials.
    t = time.perf_counter()
    oof = out_of_fold_thresholds(
        OutOfFoldShared(
            pool,
            {n: chosen[n] for n in methods},
            config.fit_stride,
            config.n_window_samples,
            config.mapping,
            config.target,
        ),
        config.threshold_folds,
        config.seed,
        config.max_false_warning_share,
        config.warning_confidence,
        engine,
    )
    del pool
    timings["warning_thresholds_s"] = time.perf_counter() - t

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
    test_shared = ScoringShared(
        models, {n: chosen[n].history_s for n in methods}, config.mapping, config.n_window_samples, config.threshold
    )
    test_episodes = [episodes[i] for i in split["test"]]
    del episodes
    scored = [
        r
        for chunk in run_tasks(
            score_chunk,
            chunked(test_episodes, config.test_chunk),
            test_shared,
            desc="mapping and scoring test",
            **engine,
        )
        for r in chunk
    ]
    timings["test_s"] = time.perf_counter() - t
    block = driver_evidence_block(
        [e for e, _ in scored],
        methods,
        REFERENCE,
        oof.thresholds,
        config.n_bootstrap,
        config.seed,
        config.max_false_warning_share,
    )
    block["warning_threshold_calibration"] = calibration_block(
        oof.choices,
        block["methods"],  # type: ignore[arg-type]
        rule=oof.rule,
        n_folds=config.threshold_folds,
        n_folds_used=oof.n_folds_used,
        target=config.max_false_warning_share,
        confidence=config.warning_confidence,
        n_calibration_trials=len(oof.records),
        fit_stride=config.fit_stride,
    )
    n_fit = sum(trial.steps.size for trial in shared.train)
    for name in methods:
        block["methods"][name].update(  # type: ignore[index]
            method_summary(
                chosen[name],
                grid_table,
                psi_avg=float(np.concatenate([psi[name] for _, psi in scored]).mean()),
                fit_s_per_frame=fit_times[name] / max(n_fit, 1),
                validation_frame_ap=val_by_name[name].frame_ap,
                validation_predict_s_per_frame=val_by_name[name].predict_s_per_frame,
            )
        )
    table = results_table(
        block,
        best,
        chosen,
        grid_table,
        {n: r.reliability.tolist() for n, r in val_by_name.items()},
        oof.rule,
        config.target,
        config.seed,
        config.n_trials,
        {part: len(split[part]) for part in ("train", "validation", "test")},
        n_fit,
    )
    timings["total_s"] = time.perf_counter() - started
    write_json(out / "sensor_models.json", table)
    from pasmap.experiments.sensor_models import plots

    plots.redraw(out, out)
    (out / "sensor_models.md").write_text(sensor_models_markdown(table), encoding="utf-8")
    write_json(out / "config.json", {"experiment": "sensor-models", **asdict(config)})
    write_json(out / "timings.json", {k: round(v, 3) for k, v in timings.items()})
    return table
