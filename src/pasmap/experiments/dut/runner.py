"""``pasmap reproduce dut``: load the clips, map every placement, run the outer folds, write the results.

1. Load the crosswalk clips and infer the crossing band from pedestrian crossings (and, for the
   record, without each clip).
2. Per ego placement: one episode per observed driver with a virtual ego behind it, mapped with
   the shared Case 1 pipeline and cut to its scored steps (:mod:`~pasmap.experiments.dut.prepare`),
   one task of the task engine per placement.
3. The outer folds (:mod:`~pasmap.experiments.dut.folds`) of every placement and split as tasks
   of the task engine (:mod:`~pasmap.experiments.dut.fold_tasks`): leave one clip out everywhere,
   leave one session out on the main placement, where each clip fold also scores the feature
   ablations, the driver evidence and the best sensor model chosen on its training clips.
4. The table and its Markdown (:mod:`~pasmap.experiments.dut.report`; its bootstrap blocks side
   by side in ``workers`` threads), the figure data and the
   figures drawn from it (:mod:`~pasmap.experiments.dut.figure_data`, :mod:`~pasmap.experiments.dut.plots`).
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from pasmap.datasets.dut import infer_dut_crosswalk, load_dut
from pasmap.datasets.dut_interactions import interactions_from_dut
from pasmap.errors import PasmapError
from pasmap.experiments.dut import plots, report
from pasmap.experiments.dut.config import BEST, DutExperimentConfig, config_dict
from pasmap.experiments.dut.figure_data import FIG5_METHODS, pick_examples, write_figure_data
from pasmap.experiments.dut.fold_tasks import FoldInputs, run_folds, split_jobs
from pasmap.experiments.dut.prepare import crosswalk_per_fold, prepare_placements
from pasmap.experiments.io import ensure_out_dir, write_json

__all__ = ["run"]


def run(
    config: DutExperimentConfig,
    dut_path: Path,
    out_dir: Path,
    progress: bool = True,
    *,
    workers: int = 2,
    scheduler: str | None = None,
) -> dict[str, Any]:
    """Run the whole study and write its tables, config, figures, figure data and timings into ``out_dir``.

    Files: ``dut_table.json``, ``dut_table.md``, ``config.json``, ``dut_crossing.png``,
    ``dut_fig5_examples.png``, ``dut_figure_data.npz`` and ``timings.json`` (wall time of each stage [s]).

    The mapping of the placements and the outer folds run on the task engine (``workers`` local
    processes, or the Dask cluster at ``scheduler``, or ``"synchronous"``), the report's bootstrap
    blocks in ``workers`` threads; the results do not depend on either, and neither is written
    to ``config.json``. BLAS/OpenMP pools are limited to one thread here and in every
    task: the fits are small, and oversubscribed k-means threads were 10-40x slower than one.
    """
    with threadpool_limits(limits=1):
        return _run(config, dut_path, out_dir, progress, workers, scheduler)


def _run(
    config: DutExperimentConfig, dut_path: Path, out_dir: Path, progress: bool, workers: int, scheduler: str | None
) -> dict[str, Any]:
    out = ensure_out_dir(out_dir)
    started = lap = time.perf_counter()
    timings: dict[str, float] = {}

    def done(name: str) -> None:
        nonlocal lap
        now = time.perf_counter()
        timings[name], lap = now - lap, now

    clips = load_dut(dut_path, clips=config.clips, scene="intersection")
    by_name = {c.name: c for c in clips}
    estimate = infer_dut_crosswalk(clips)
    per_fold = crosswalk_per_fold(clips, estimate)
    done("load_s")
    episodes = {}
    for placement in config.placements:
        inter = replace(config.interactions, ego_behind_m=placement.behind_m, ego_left_m=placement.left_m)
        episodes[placement.name] = interactions_from_dut(clips, estimate.crosswalk, inter)
        if len(episodes[placement.name]) < 2:
            n = len(episodes[placement.name])
            raise PasmapError(f"{dut_path}: found {n} observed-driver interaction(s); need at least 2")
    data = prepare_placements(episodes, by_name, config, scheduler=scheduler, workers=workers, progress=progress)
    done("mapping_s")
    main, *others = config.placements
    main_data = data[main.name]
    examples = pick_examples(main_data, window_s=config.mapping.window.window_s)
    main_options = {
        "feature_ablations": True,
        "best_model": bool(config.best_candidates),
        "evidence": True,
        "examples": tuple(examples),
    }
    jobs = split_jobs(main_data, main.name, "clip", **main_options)
    with_sessions = len({d.group("session") for d in main_data}) >= 2
    if with_sessions:
        jobs += split_jobs(main_data, main.name, "session")
    for placement in others:
        jobs += split_jobs(data[placement.name], placement.name, "clip")
    splits = run_folds(jobs, FoldInputs(config, data), scheduler=scheduler, workers=workers, progress=progress)
    done("folds_s")
    clip_split = splits[(main.name, "clip")]
    session_split = splits[(main.name, "session")] if with_sessions else None
    # The bootstrap blocks side by side in threads: their work is numpy's, which releases the GIL,
    # and each block is the same function of the same folds whatever runs beside it.
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        summaries = {key: pool.submit(report.summarise, split, config) for key, split in splits.items()}
        evidence = pool.submit(report.evidence_entry, clip_split, config)
        best = pool.submit(report.best_entry, clip_split, config) if BEST in clip_split.scores else None
        summary = summaries[(main.name, "clip")].result()
        placements = {main.name: report.placement_entry(main, main_data, summary)}
        for placement in others:
            p_summary = summaries[(placement.name, "clip")].result()
            placements[placement.name] = report.placement_entry(placement, data[placement.name], p_summary)
        table = report.results_table(
            config, main_data, summary, clip_split, session_split, placements, estimate, per_fold,
            session_summary=summaries[(main.name, "session")].result() if with_sessions else None,
            evidence_block=evidence.result(),
            best=best.result() if best is not None else None,
        )  # fmt: skip
    done("report_s")
    maps = {key: {name: m[name] for name in FIG5_METHODS} for key, m in clip_split.maps.items()}
    write_figure_data(out, dut_path, clips, estimate, main_data, examples, maps)
    plots.redraw(out, out)
    done("figures_s")
    write_json(out / "dut_table.json", table)
    (out / "dut_table.md").write_text(report.dut_markdown(table), encoding="utf-8")
    write_json(out / "config.json", {"experiment": "dut", "dut": str(dut_path), **config_dict(config)})
    timings["total_s"] = time.perf_counter() - started
    write_json(out / "timings.json", {k: round(v, 3) for k, v in timings.items()})  # wall times differ run to run
    table["_run_time_s"] = round(time.perf_counter() - started, 1)  # not written: files stay reproducible
    return table
