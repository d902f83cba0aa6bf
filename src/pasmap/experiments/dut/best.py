"""The best driver sensor model on DUT: the results block, its markdown and ``--best-candidates``.

``pasmap reproduce dut`` chooses a sensor model in every leave-one-clip-out fold on that fold's
training clips (:func:`pasmap.experiments.dut.folds.evaluate_fold` with ``best_model``); this
module holds what is reported about the choice.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, cast

from pasmap.evaluation.driver_evidence import TrialEvidence
from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.experiments.argtypes import name_list
from pasmap.experiments.dut.config import BEST, BEST_CANDIDATES, BEST_DISTANCE_ONLY
from pasmap.experiments.dut.scoring import InteractionScores, bootstrap_summary
from pasmap.experiments.io import markdown_table

__all__ = ["best_block", "best_candidates_from_arg", "best_markdown"]


def best_block(
    scores: Mapping[str, Sequence[InteractionScores]],
    folds: list[dict[str, Any]],
    evidence: Sequence[TrialEvidence],
    warning: Mapping[str, Mapping[str, float]],
    candidates: Sequence[str],
    reference: str,
    base_rate: str,
    n_bootstrap: int,
    seed: int,
) -> dict[str, Any]:
    """What the per-fold choice of sensor model picked, and how the result compares.

    Parameters
    ----------
    scores : mapping of method -> sequence of InteractionScores
        Held-out scores of every method (with :data:`BEST`, :data:`BEST_DISTANCE_ONLY`,
        ``reference`` and ``base_rate``), in interaction order.
    folds : list of dict
        Per fold: ``held_out`` and the selection's record under :data:`BEST`.
    evidence, warning
        Driver-evidence records of the held-out interactions and each method's warning
        thresholds by clip.
    candidates : sequence of str
    reference, base_rate : str
        The distance-only reference and the base-rate (prior only) method.
    n_bootstrap, seed : int
        As every other table: the same resamples of interactions.

    Returns
    -------
    dict
        ``candidates``, ``criterion``, ``wins``, ``chosen_by_clip`` and ``comparisons``:
        :data:`BEST` against the reference, against its own distance-only version (do speed and
        acceleration add to the base rate and the car's position?) and against the base rate
        alone, each with psi, AUROC and Brier of hidden cells (``{value, ci95}``) and the
        driver-evidence differences (``[diff, lo, hi]``), best model minus the other.
    """
    chosen = {f["held_out"]: f[BEST]["chosen"] for f in folds}
    comparisons = {}
    for key, against in (
        ("vs_reference", reference),
        ("speed_and_acceleration_add", BEST_DISTANCE_ONLY),
        ("vs_base_rate", base_rate),
    ):
        pair = {BEST: scores[BEST], against: scores[against]}
        hidden = cast(
            dict[str, Any], bootstrap_summary(pair, n_bootstrap, seed, (against,))[BEST][f"delta_vs_{against}"]
        )
        paired = cast(
            dict[str, Any],
            driver_evidence_block(
                evidence, [against, BEST], against, {m: warning[m] for m in (against, BEST)}, n_bootstrap, seed
            )["paired_vs_reference"],
        )
        comparisons[key] = {
            "against": against,
            "psi_avg": hidden["avg"],
            "auroc_hidden": hidden["auroc_hidden"],
            "brier_hidden": hidden["brier_hidden"],
            **paired[BEST],
        }
    return {
        "candidates": list(candidates),
        "criterion": "mean log-loss of hidden scored cells, inner folds grouped by clip on the fold's training clips",
        "wins": {name: sum(c == name for c in chosen.values()) for name in candidates},
        "chosen_by_clip": chosen,
        "comparisons": comparisons,
    }


def best_markdown(block: dict[str, Any]) -> str:
    """The best-model section: how often each candidate won a fold, and the paired comparisons."""
    text = "## Best sensor model, chosen on training clips\n\n"
    text += (
        f"In each leave-one-clip-out fold, a sensor model is chosen among {', '.join(block['candidates'])} by the "
        f"{block['criterion']} (the held-out clip is never seen), then fitted on all the fold's training clips. "
        "Its distance-only version is the same family on the distance feature (for k-means: the reference).\n\n"
    )
    text += markdown_table(["Sensor model", "folds won"], [[name, str(n)] for name, n in block["wins"].items()])

    def delta(d: dict[str, Any], digits: int) -> str:
        return f"{d['value']:+.{digits}f} [{d['ci95'][0]:+.{digits}f}, {d['ci95'][1]:+.{digits}f}]"

    def paired(v: list[float | None], digits: int) -> str:
        if v[0] is None or v[0] != v[0]:
            return "n/a"
        return f"{v[0]:+.{digits}f} [{v[1]:+.{digits}f}, {v[2]:+.{digits}f}]"

    rows = []
    for key, title in (
        ("vs_reference", "minus the reference (distance only)"),
        ("speed_and_acceleration_add", "minus its distance-only version (do speed and acceleration add?)"),
        ("vs_base_rate", "minus the base rate (calibrated prior, no driver)"),
    ):
        c = block["comparisons"][key]
        rows.append(
            [
                f"Best {title}",
                delta(c["auroc_hidden"], 3),
                delta(c["brier_hidden"], 3),
                paired(c["pedestrian_cell_ap"], 3),
                paired(c["frame_ap"], 3),
                paired(c["lead_time_s_mean"], 2),
                delta(c["psi_avg"], 2),
            ]
        )
    text += "\nPaired differences, 95% bootstrap intervals over interactions (same resamples as every table):\n\n"
    text += markdown_table(
        ["Difference", "AUROC hidden", "Brier hidden", "ped.-cell AP", "frame AP", "mean lead [s]", "psi avg"], rows
    )
    return text


def best_candidates_from_arg(text: str | None) -> tuple[str, ...]:
    """``--best-candidates``: names of :data:`BEST_CANDIDATES`, or "none"."""
    if text is None:
        return tuple(BEST_CANDIDATES)
    if text.strip() == "none":
        return ()
    return name_list(text, "--best-candidates", tuple(BEST_CANDIDATES), "sensor model", or_else=", or 'none'")
