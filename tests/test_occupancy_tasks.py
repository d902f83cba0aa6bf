"""The test-scoring task simulates its own trials: the records are those of the study's trials;
the figure examples are picked from candidate records and only the picked trial is loaded."""

from __future__ import annotations

import numpy as np

from pasmap.experiments.occupancy.figure_data import EXAMPLES, Candidate, example_steps_of, pick_example
from pasmap.experiments.occupancy.tasks import ScoringShared, score_chunk
from pasmap.experiments.scoring import HistogramSums, score_frames
from pasmap.pipeline import MappingConfig, map_episode
from pasmap.sim import StudyConfig, reaction_onset_steps, simulate_study

STUDY = StudyConfig(n_trials=12)
SEED = 3


def test_a_scoring_task_scores_the_study_s_own_trials():
    mapping = MappingConfig()
    episodes = simulate_study(STUDY, SEED)
    indices = [7, 2, 11]
    chunk = score_chunk(indices, ScoringShared(mapping, study=STUDY, seed=SEED))
    chosen = [episodes[i] for i in indices]
    sums = HistogramSums()
    onsets = reaction_onset_steps(STUDY, SEED, chosen, indices)
    for got, episode, onset in zip(chunk.trials, chosen, onsets, strict=True):
        want = score_frames(
            map_episode(episode, mapping), episode.labels.get("pedestrian", "unknown"), {}, mapping, 0.6,
            None, None, sums, oracle=True, onset_step=onset,
        )  # fmt: skip
        assert got.episode_id == episode.episode_id and got.group == episode.group
        assert got.tau.tobytes() == want.tau.tobytes()
        assert got.psi.keys() == want.psi.keys()
        for m in want.psi:
            assert got.psi[m].tobytes() == want.psi[m].tobytes()
        for m in want.evidence.frame_score:
            assert got.evidence.frame_score[m].tobytes() == want.evidence.frame_score[m].tobytes()
    assert chunk.sums.counts == sums.counts


def test_an_example_is_picked_from_candidates_and_only_it_is_loaded():
    mapping = MappingConfig()
    episodes = simulate_study(STUDY, SEED)
    candidates = [Candidate.of(e) for e in episodes]
    steps = {}
    for e in episodes:
        found = example_steps_of(e, map_episode(e, mapping), mapping.window.window_s)
        if found is not None:
            steps[e.episode_id] = found
    picked_any = False
    for _, responses, sign in EXAMPLES:
        loaded: list[int] = []

        def load(j: int, loaded: list[int] = loaded) -> object:
            loaded.append(j)
            return episodes[j]

        def found(c: Candidate, sign: float = sign) -> tuple[float, int] | None:
            return steps[c.episode_id][sign]

        known = pick_example(candidates, responses, mapping, sign, load, found=found)
        assert len(loaded) == (0 if known is None else 1)
        mapped = pick_example(candidates, responses, mapping, sign, lambda j: episodes[j])  # each candidate mapped
        assert (known is None) == (mapped is None)
        if known is not None and mapped is not None:
            picked_any = True
            assert known[0] is episodes[loaded[0]] and known[0] is mapped[0]
            assert known[2] == mapped[2]
            assert np.array_equal(known[1].truth, mapped[1].truth)
    assert picked_any
