"""Window features and actionlet clustering."""

from __future__ import annotations

import os

import numpy as np
import pytest

from pasmap.actionlets import ActionletEncoder, WindowSpec, acceleration_mps2, window_features


def test_window_features_closed_form():
    t = np.arange(0, 3, 1 / 30)
    speed = 5.0 + 0.5 * t  # constant acceleration 0.5 m/s^2
    distance = 40.0 - 5.0 * t - 0.25 * t**2
    accel = acceleration_mps2(t, speed)
    assert accel[0] == 0.0
    np.testing.assert_allclose(accel[1:], 0.5)
    features, valid = window_features(t, distance, speed, accel)
    assert features.shape == (t.size, 21)
    assert valid.tolist() == (t >= 0.5 - 1e-9).tolist()
    step = 45
    expected_times = t[step] + np.linspace(-0.5, 0, 10)
    np.testing.assert_allclose(features[step, 1:11], 5.0 + 0.5 * expected_times)
    np.testing.assert_allclose(features[step, 11:], 0.5)
    assert features[step, 0] == distance[step]


def test_features_are_causal():
    t = np.arange(0, 2, 1 / 30)
    speed = np.where(t < 1.0, 5.0, 0.0)
    feats, _ = window_features(t, np.zeros_like(t), speed, acceleration_mps2(t, speed))
    before = np.searchsorted(t, 1.0) - 1
    assert (feats[before, 1:11] == 5.0).all()  # a change in the future is invisible


def test_encoder_finds_separated_clusters_and_is_deterministic():
    rng = np.random.default_rng(0)
    centres = rng.normal(0, 10, (4, 21))
    x = np.concatenate([c + rng.normal(0, 0.1, (50, 21)) for c in centres])
    enc = ActionletEncoder(n_actions=4, random_state=3).fit(x)
    labels = enc.predict(x)
    for block in range(4):
        assert len(set(labels[block * 50 : (block + 1) * 50])) == 1
    again = ActionletEncoder(n_actions=4, random_state=3).fit(x).predict(x)
    np.testing.assert_array_equal(labels, again)
    np.testing.assert_allclose(np.sort(enc.centroids()[:, 0]), np.sort(centres[:, 0]), atol=0.1)


def test_invalid():
    with pytest.raises(ValueError):
        WindowSpec(window_s=0)
    with pytest.raises(ValueError, match="group_weighting"):
        ActionletEncoder(n_actions=2, group_weighting="bogus").fit(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="at least n_actions"):
        ActionletEncoder(n_actions=10).fit(np.zeros((5, 3)))


def test_fast_predict_agrees_with_kmeans():
    rng = np.random.default_rng(7)
    x = rng.normal(size=(3000, 21)) * rng.uniform(0.1, 10, 21)
    enc = ActionletEncoder(n_actions=10, group_weighting="equal", random_state=0).fit(x[:2000])
    np.testing.assert_array_equal(enc.predict(x), enc.kmeans_.predict(enc.transform(x)))
    with pytest.raises(ValueError, match="shape"):
        enc.predict(x[:, :5])


def test_an_encoder_keeps_nothing_per_training_row():
    """Encoders travel between processes and are kept by every fitted model: fitted on 50 times
    the rows, one pickles to the same size (k-means' labels of the rows are not kept)."""
    import pickle

    rng = np.random.default_rng(3)
    small, large = (ActionletEncoder(n_actions=5).fit(rng.normal(size=(n, 7))) for n in (400, 20_000))
    assert abs(len(pickle.dumps(large)) - len(pickle.dumps(small))) < 200
    assert not hasattr(large.kmeans_, "labels_")


def _blobs(n_per: int = 600, k: int = 12) -> np.ndarray:
    rng = np.random.default_rng(4)
    return np.concatenate([rng.normal(loc=rng.normal(size=5) * 3, size=(n_per, 5)) for _ in range(k)])


def test_centres_do_not_depend_on_the_openmp_threads_around_the_fit():
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits

    x = _blobs()
    by_threads = {}
    for threads in (1, 2, 4):
        with threadpool_limits(limits=threads):
            by_threads[threads] = ActionletEncoder(12, random_state=3).fit(x).centers_.tobytes()
    assert by_threads[1] == by_threads[2] == by_threads[4]
    # what the encoder guards against: scikit-learn's own fit, in standardised units, on two threads
    encoder = ActionletEncoder(12, random_state=3).fit(x)
    z = encoder.transform(x)
    with threadpool_limits(limits=2):
        two = KMeans(12, n_init=4, random_state=3).fit(z).cluster_centers_
    with threadpool_limits(limits=1):
        one = KMeans(12, n_init=4, random_state=3).fit(z).cluster_centers_
    assert one.tobytes() == encoder.centers_.tobytes()
    if (os.cpu_count() or 1) >= 2:  # with one core there is one thread whatever the limit
        assert two.tobytes() != one.tobytes()
