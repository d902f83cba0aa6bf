"""The public Python API: package re-exports, the not-fitted convention, fit's window masking, and
the README's example (run exactly as printed there)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sklearn.exceptions

import pasmap
from pasmap.errors import PasmapError
from pasmap.imputation import ImputationConfig, NotFittedError, PeopleAsSensors, TooFewMapsError
from pasmap.lidar import CellState, InverseSensorModel

REPO = Path(__file__).resolve().parents[1]


def _readme_example() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the Python API section should hold exactly one python example"
    return blocks[0]


def test_readme_example_runs_as_printed(capsys):
    exec(compile(_readme_example(), "README.md (Python API)", "exec"), {"__name__": "readme_example"})
    printed = capsys.readouterr().out
    assert printed.startswith("(1, 20, 30)")
    low, high = (float(v) for v in printed.split()[3:5])
    assert 0.0 < low <= high < 1.0


def test_every_public_name_resolves_and_import_is_light():
    assert set(pasmap.__all__) == {"DataFormatError", "PasmapError", "__version__", *pasmap._LAZY}
    for name in pasmap.__all__:
        assert getattr(pasmap, name) is not None, name
    # A fresh interpreter: importing the package pulls in neither scikit-learn nor numpy.
    code = "import sys, pasmap; print('sklearn' in sys.modules, 'numpy' in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={"PYTHONPATH": str(REPO / "src"), "PATH": ""},
    )
    assert result.stdout.split() == ["False", "False"]
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        _ = pasmap.nothing_here


def _training_set(n: int = 120, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, 21))
    truth = rng.random((n, 4, 5)) < (0.2 + 0.6 * (features[:, :1, None] > 0))
    return features, truth


@pytest.mark.parametrize("method", ["posterior", "actions", "prior_log_odds"])
def test_use_before_fit_raises_not_fitted(method):
    model = PeopleAsSensors()
    args = {
        "posterior": (np.zeros((1, 21)), np.zeros((1, 4, 5), dtype=np.int8), InverseSensorModel()),
        "actions": (np.zeros((1, 21)),),
        "prior_log_odds": (np.zeros((1, 4, 5), dtype=np.int8), InverseSensorModel()),
    }[method]
    with pytest.raises(NotFittedError, match=rf"not fitted yet.*before {method}\(\)") as caught:
        getattr(model, method)(*args)
    # scikit-learn's convention: catchable as its NotFittedError, ValueError and AttributeError.
    assert isinstance(caught.value, sklearn.exceptions.NotFittedError | ValueError | AttributeError)
    assert isinstance(caught.value, PasmapError)


def test_valid_step_masks_rows_like_dropping_them():
    features, truth = _training_set()
    keep = np.arange(features.shape[0]) % 3 != 0
    # Rows outside the window get features no real row has: they would move the clusters.
    polluted = features.copy()
    polluted[~keep] = 50.0
    config = ImputationConfig(n_actions=4)
    masked = PeopleAsSensors(config).fit(polluted, truth, valid_step=keep)
    dropped = PeopleAsSensors(config).fit(features[keep], truth[keep])
    unmasked = PeopleAsSensors(config).fit(polluted, truth)
    states = np.full((3, 4, 5), CellState.UNKNOWN, dtype=np.int8)
    probe = features[:3]
    same = masked.posterior(probe, states, InverseSensorModel())
    np.testing.assert_array_equal(same, dropped.posterior(probe, states, InverseSensorModel()))
    assert not np.array_equal(same, unmasked.posterior(probe, states, InverseSensorModel()))


def test_fit_refuses_bad_rows_and_shapes():
    features, truth = _training_set(40)
    with_nan = features.copy()
    with_nan[3, 5] = np.nan
    with pytest.raises(ValueError, match="1 feature row"):
        PeopleAsSensors(ImputationConfig(n_actions=2)).fit(with_nan, truth)
    keep = np.ones(40, dtype=bool)
    keep[3] = False  # masking the NaN row makes the same data acceptable
    PeopleAsSensors(ImputationConfig(n_actions=2)).fit(with_nan, truth, valid_step=keep)
    with pytest.raises(ValueError, match="valid_step must be a boolean array of shape"):
        PeopleAsSensors(ImputationConfig(n_actions=2)).fit(features, truth, valid_step=np.ones(39, dtype=bool))
    with pytest.raises(ValueError, match="features must have shape"):
        PeopleAsSensors(ImputationConfig(n_actions=2)).fit(features[:-1], truth)
    with pytest.raises(TooFewMapsError, match="k = 50 actionlets need at least 50 training maps"):
        PeopleAsSensors(ImputationConfig(n_actions=50)).fit(features, truth)
