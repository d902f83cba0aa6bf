"""The DUT outer folds as engine tasks: which folds share a task (and so their fitted encoders)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from pasmap.errors import PasmapError
from pasmap.experiments.dut.fold_tasks import _tasks, split_jobs


def _interaction(episode_id: str, clip: str, session: str) -> SimpleNamespace:
    labels = {"clip": clip, "session": session}
    return SimpleNamespace(
        episode=SimpleNamespace(episode_id=episode_id, labels=labels),
        group=lambda split: labels["clip" if split == "clip" else "session"],
    )


def test_folds_holding_out_the_same_interactions_share_a_task():
    # clips a and b form one session; c is its own session; the other placement lost c's driver
    main = [_interaction("a/1", "a", "ab"), _interaction("b/1", "b", "ab"), _interaction("c/1", "c", "c")]
    other = main[:2]
    jobs = split_jobs(main, "main", "clip") + split_jobs(main, "main", "session") + split_jobs(other, "side", "clip")
    tasks = _tasks(jobs, {"main": main, "side": other})
    named = [[(j.placement, j.split, j.held_out) for j in task] for task in tasks]
    assert named == [
        [("main", "clip", "a"), ("side", "clip", "a")],
        [("main", "clip", "b"), ("side", "clip", "b")],
        [("main", "clip", "c"), ("main", "session", "c")],
        [("main", "session", "ab")],
    ]


def test_a_split_needs_two_groups():
    with pytest.raises(PasmapError, match="only one group"):
        split_jobs([_interaction("a/1", "a", "s"), _interaction("a/2", "a", "s")], "main", "session")
