"""Case 2 report: Table II as ``table2.json`` content, as Markdown, and the run's config record."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from pasmap.datasets.jaad import JaadDataset
from pasmap.experiments.landmarks.config import LandmarkConfig
from pasmap.experiments.landmarks.models import SplitResult, mean_of, point_mass_range, summarise
from pasmap.experiments.landmarks.results import ACTIONS, CONTEXT_NAMES, PAPER_TABLE2

__all__ = ["config_record", "markdown", "table2"]


def _mean_range(per_split: list[dict], key: str) -> dict:
    """Mean over splits of a per-action point-mass range (NaN where an action has no sample)."""
    return {
        name: {bound: float(np.mean([s[key][name][bound] for s in per_split])) for bound in ("min_cell", "max_cell")}
        for name in ACTIONS
    }


def table2(results: list[SplitResult], counts: list, config: LandmarkConfig, *, separate_test: bool) -> dict:
    per_split = []
    for result, (n_tr, n_te, v_tr, v_te) in zip(results, counts, strict=True):
        entry: dict[str, Any] = {"seed": result.seed}
        for key, scores in result.scores.items():
            entry[key] = {
                "soft": summarise(scores, hard=False),
                "hard": summarise(scores, hard=True),
            }
        entry["point_mass_range"] = point_mass_range(result.test)
        entry["point_mass_range_hard"] = point_mass_range(result.test, hard=True)
        entry["extended_model"] = asdict(result.extended_spec)
        entry["cv_table"] = result.cv_table
        entry.update(n_train_samples=n_tr, n_test_samples=n_te, n_train_videos=v_tr, n_test_videos=v_te)
        per_split.append(entry)

    def mean(key: str, kind: str) -> dict:
        return mean_of([s[key][kind] for s in per_split])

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
        "empirical_reference": {
            **mean("empirical_reference", "soft"),
            "hard": mean("empirical_reference", "hard"),
        },
        "point_mass_range": _mean_range(per_split, "point_mass_range"),
        "point_mass_range_hard": _mean_range(per_split, "point_mass_range_hard"),
        "paper": {
            name: dict(zip(("uniform_prior", "people_as_sensors", "improvement_ratio"), v, strict=True))
            for name, v in PAPER_TABLE2.items()
        },
        "n_train_samples": int(round(np.mean([c[0] for c in counts]))),
        "n_test_samples": int(round(np.mean([c[1] for c in counts]))),
        "n_train_videos": int(round(np.mean([c[2] for c in counts]))),
        "n_test_videos": int(round(np.mean([c[3] for c in counts]))),
        "seed": config.seed,
        "n_splits": len(results),
        "selection_criterion": config.selection_criterion,
        "samples": config.samples,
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


def markdown(table: dict) -> str:
    ext, orc = table["extended"], table["empirical_reference"]
    lines = [
        "# Table II: probability of the pedestrian at its ground-truth location, per action",
        "",
        f"Evaluation: {table['evaluation']}; {table['n_train_videos']} training and "
        f"{table['n_test_videos']} test videos, {table['n_train_samples']} training and "
        f"{table['n_test_samples']} test samples per split (seed {table['seed']}); samples: "
        f"{table['samples']}.",
        "Soft ground truth (Gaussian cell masses). 'Linear' is the paper's model (linear logit in X, Z);",
        "'extended' is chosen by grouped CV inside the training videos; 'reference' is the posterior",
        "from the test set's own empirical p(a | cell) under the same uniform prior (a reference that",
        "uses the test labels, not an upper bound: see the point-mass range below).",
        "",
        "| Action | Paper prior | Paper ours | Paper ratio | Prior | Linear | Ratio | Extended | Ratio | Reference | Ratio | n test |",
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
        "| Action | Linear | Extended | Reference |",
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
        "Bound on any posterior that depends on the action alone (the linear model, the reference):",
        "its mean score lies between all mass on the least and on the most populated cell.",
        "",
        "| Action | Paper ours | Least cell (soft) | Most cell (soft) | Least (hard) | Most (hard) | n test |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in ACTIONS:
        soft, hard = table["point_mass_range"][name], table["point_mass_range_hard"][name]
        lines.append(
            f"| {name.replace('_', ' ').capitalize()} | "
            f"{_fmt(table['paper'][name]['people_as_sensors'])} | {_fmt(soft['min_cell'])} | "
            f"{_fmt(soft['max_cell'])} | {_fmt(hard['min_cell'])} | {_fmt(hard['max_cell'])} | "
            f"{table['actions'][name]['n_test_samples']} |"
        )
    models = ", ".join(f"degree {m['degree']}, C={m['C']:g}, context {m['context']}" for m in ext["selected_models"])
    lines += [
        "",
        f"Extended models selected per split ({table['selection_criterion']}): {models}.",
        "",
    ]
    return "\n".join(lines)


def config_record(config: LandmarkConfig, train: JaadDataset, test: JaadDataset | None) -> dict:
    record = asdict(config)
    record["jaad"] = train.source
    record["test_jaad"] = test.source if test is not None else None
    record["context_names"] = list(CONTEXT_NAMES)
    record["actions"] = list(ACTIONS)
    return record
