"""The trial store gives back every array of every record bit for bit, and the reports read a
store as they read the list of records: the same numbers."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pasmap.evaluation.driver_evidence import TrialEvidence, dense_histogram, lead_time_curve
from pasmap.evaluation.evidence_block import driver_evidence_block
from pasmap.experiments.occupancy.figure_data import fig6_data, lead_time_data
from pasmap.experiments.scoring import TrialResult
from pasmap.experiments.trial_store import TrialStore
from test_evidence_resampling import _trials

METHODS = ("a", "b")


def _results(seed: int, n: int, loso_every: int = 2) -> list[TrialResult]:
    """Random records around :func:`_trials`' evidence: psi, empty-penalty frames, and a
    leave-one-subject-out record on every ``loso_every``-th trial."""
    rng = np.random.default_rng(seed)
    evidence = _trials(seed, n)
    loso = _trials(seed + 1, n, dense_cells=True)
    out = []
    for i, (ev, lo) in enumerate(zip(evidence, loso, strict=True)):
        steps = ev.time_s.size
        lo = TrialEvidence(ev.episode_id, ev.group, ev.time_s, ev.frame_positive, ev.pedestrian_hidden,
                           ev.pedestrian_seen, {m: lo.frame_score[m][:steps] if lo.frame_score[m].size >= steps
                                                else np.resize(lo.frame_score[m], steps) for m in METHODS},
                           dict(lo.cell_histograms))  # fmt: skip
        out.append(
            TrialResult(
                episode_id=ev.episode_id,
                group=f"s{i % 3}",
                behaviour=("walk", "run")[i % 2],
                tau=np.linspace(0.0, 1.0, steps),
                psi={m: rng.random(steps) * 100 for m in METHODS},
                empty_penalty={m: rng.random(steps) < 0.1 for m in METHODS},
                evidence=ev,
                loso_evidence=lo if i % loso_every == 0 else None,
            )
        )
    return out


def _same_evidence(a: TrialEvidence, b: TrialEvidence) -> None:
    assert (a.episode_id, a.group) == (b.episode_id, b.group)
    for name in ("time_s", "frame_positive", "pedestrian_hidden", "pedestrian_seen"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y)
    assert list(a.frame_score) == list(b.frame_score)
    for m in a.frame_score:
        assert a.frame_score[m].dtype == b.frame_score[m].dtype
        assert a.frame_score[m].tobytes() == b.frame_score[m].tobytes()
    assert list(a.cell_histograms) == list(b.cell_histograms)
    for m in a.cell_histograms:
        assert np.array_equal(dense_histogram(a.cell_histograms[m]), dense_histogram(b.cell_histograms[m]))
    assert a.t_lidar == b.t_lidar and a.has_hidden_pedestrian == b.has_hidden_pedestrian


def _same(a: TrialResult, b: TrialResult) -> None:
    assert (a.episode_id, a.group, a.behaviour) == (b.episode_id, b.group, b.behaviour)
    assert a.tau.tobytes() == b.tau.tobytes()
    for field in ("psi", "empty_penalty"):
        x, y = getattr(a, field), getattr(b, field)
        assert list(x) == list(y)
        for m in x:
            assert x[m].dtype == y[m].dtype and x[m].tobytes() == y[m].tobytes()
    _same_evidence(a.evidence, b.evidence)
    assert (a.loso_evidence is None) == (b.loso_evidence is None)
    if a.loso_evidence is not None:
        _same_evidence(a.loso_evidence, b.loso_evidence)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.integers(1, 4))
def test_a_store_gives_back_every_record_bit_for_bit(seed, n, loso_every):
    results = _results(seed, n, loso_every)
    with TrialStore() as store:
        store.extend(results)
        assert len(store) == n
        for got, want in zip(store, results, strict=True):
            _same(got, want)
        _same(store[-1], results[-1])
        for got, want in zip(store[1::2], results[1::2], strict=True):
            _same(got, want)
        for got, want in zip(store.evidence(), (r.evidence for r in results), strict=True):
            _same_evidence(got, want)
        loso = [r.loso_evidence for r in results if r.loso_evidence is not None]
        assert len(store.loso_evidence()) == len(loso)
        for got, want in zip(store.loso_evidence(), loso, strict=True):
            _same_evidence(got, want)
        with pytest.raises(IndexError):
            store[n]
        with pytest.raises(KeyError):
            store[0].psi["nowhere"]


def test_the_reports_read_a_store_as_the_list_of_records():
    results = _results(11, 60)
    with TrialStore() as store:
        store.extend(results)
        for records in ([r.evidence for r in results], store.evidence()):
            assert records[0].frame_score.keys() == {"a", "b"}
        listed = driver_evidence_block([r.evidence for r in results], list(METHODS), "a", {"a": 0.3, "b": 0.6}, 200, 3)
        stored = driver_evidence_block(store.evidence(), list(METHODS), "a", {"a": 0.3, "b": 0.6}, 200, 3)
        assert repr(listed) == repr(stored)  # NaNs included
        grid = np.linspace(0.0, 1.0, 17)
        for m in METHODS:
            for got, want in zip(
                lead_time_curve(store.evidence(), m, grid),
                lead_time_curve([r.evidence for r in results], m, grid),
                strict=True,
            ):
                assert got.tobytes() == want.tobytes()
        stored_curves = lead_time_data(store.evidence(), list(METHODS), {"a": 0.3, "b": 0.6})
        listed_curves = lead_time_data([r.evidence for r in results], list(METHODS), {"a": 0.3, "b": 0.6})
        assert repr(stored_curves) == repr(listed_curves)
        assert repr(fig6_data(store)) == repr(fig6_data(results))


def test_a_pickled_view_carries_its_arrays_and_a_closed_store_its_folder_goes():
    results = _results(5, 4)
    store = TrialStore()
    store.extend(results)
    folder = Path(store._root)
    assert folder.is_dir() and store.nbytes > 0
    copied = pickle.loads(pickle.dumps(store[2]))
    whole = pickle.loads(pickle.dumps(store))
    store.close()
    assert not folder.exists()
    _same(copied, results[2])
    assert isinstance(copied.psi, dict) and isinstance(whole, list)
    for got, want in zip(whole, results, strict=True):
        _same(got, want)


def test_records_that_differ_in_their_arrays_are_refused(tmp_path):
    first, second = _results(2, 2)
    with TrialStore(tmp_path) as store:
        store.append(first)
        lacking = TrialResult(
            second.episode_id, second.group, second.behaviour, second.tau,
            {"a": second.psi["a"]}, dict(second.empty_penalty), second.evidence, second.loso_evidence,
        )  # fmt: skip
        with pytest.raises(ValueError, match=r"lacks \['psi/b'\]"):
            store.append(lacking)
        store.append(second)  # nothing of the refused record was written
        assert len(store) == 2
        _same(store[1], second)
    retyped = TrialResult(
        second.episode_id, second.group, second.behaviour, second.tau.astype(np.float32),
        dict(second.psi), dict(second.empty_penalty), second.evidence, None,
    )  # fmt: skip
    with TrialStore(tmp_path) as store:
        store.append(first)
        with pytest.raises(TypeError, match="float32"):
            store.append(retyped)
    assert list(tmp_path.iterdir()) == []  # the folders made under tmp_path are gone


def test_compact_and_dense_cell_histograms_come_back_as_the_same_counts():
    results = _results(9, 3, loso_every=1)
    for r in results:  # compact in the split-by-trial records, dense in the leave-one-subject-out ones
        assert all(not isinstance(h, np.ndarray) for h in r.evidence.cell_histograms.values())
        assert all(isinstance(h, np.ndarray) for h in r.loso_evidence.cell_histograms.values())
    with TrialStore() as store:
        store.extend(results)
        for got, want in zip(store, results, strict=True):
            for record, wanted in ((got.evidence, want.evidence), (got.loso_evidence, want.loso_evidence)):
                for m in METHODS:
                    assert record.cell_histograms[m].dtype == np.int64
                    assert record.cell_histograms[m].shape == (2, 1000)
                    assert np.array_equal(record.cell_histograms[m], dense_histogram(wanted.cell_histograms[m]))


def test_evidence_records_of_their_own_come_back_and_their_files_go_with_the_last_view():
    import gc

    evidence = _trials(4, 9)
    store = TrialStore()
    folder = Path(store._root)
    views = store.add_evidence(evidence[:5], "out_of_fold")
    views += store.add_evidence(evidence[5:], "out_of_fold")
    others = store.add_evidence(_trials(6, 3, dense_cells=True), "other")
    assert len(store) == 0  # no trial records: evidence records only
    for got, want in zip(views, evidence, strict=True):
        _same_evidence(got, want)
    assert len(others) == 3
    with pytest.raises(ValueError, match="a trial record's own"):
        store.add_evidence(evidence, "loso")
    del store, others
    gc.collect()
    assert folder.is_dir()  # the views still read the files
    _same_evidence(views[-1], evidence[-1])
    del views, got
    gc.collect()
    assert not folder.exists()
