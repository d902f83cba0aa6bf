"""The figure data of ``reproduce occupancy`` survives its two files unchanged (npz + JSON, no pickle)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pasmap.errors import PasmapError
from pasmap.experiments.occupancy import figure_data


def test_save_then_load_gives_back_every_value(tmp_path):
    data = {
        "note": "seed 0",
        "k": 4,
        "share": 0.1,
        "nothing": None,
        "panel": {"grid": np.arange(6, dtype=np.int64).reshape(2, 3), "title": "a"},
        "shapes": [np.array([[0.5, 1.0], [2.0, 3.25]]), np.zeros(0)],
        "cell": [3, 7],
        "flags": np.array([True, False, True]),
    }
    figure_data.save(tmp_path, data)
    back = figure_data.load(tmp_path)
    assert set(back) == set(data)
    assert back["note"] == "seed 0" and back["k"] == 4 and back["share"] == 0.1 and back["nothing"] is None
    assert back["cell"] == [3, 7] and back["panel"]["title"] == "a"
    np.testing.assert_array_equal(back["panel"]["grid"], [[0, 1, 2], [3, 4, 5]])
    assert back["panel"]["grid"].dtype == np.int64
    np.testing.assert_array_equal(back["shapes"][0], [[0.5, 1.0], [2.0, 3.25]])
    assert back["shapes"][1].shape == (0,)
    assert back["flags"].dtype == bool and back["flags"].tolist() == [True, False, True]
    # The arrays are in the npz, not in the JSON.
    plain = json.loads((tmp_path / "figure_data.json").read_text())
    assert "0.5" not in json.dumps(plain["shapes"])
    with np.load(tmp_path / "figure_data.npz", allow_pickle=False) as arrays:
        assert "panel/grid" in arrays.files


def test_load_names_the_missing_file(tmp_path):
    with pytest.raises(PasmapError, match="figure_data.json.*pasmap reproduce occupancy"):
        figure_data.load(tmp_path)


def test_redraw_refuses_a_figure_it_does_not_know():
    from pasmap.experiments.occupancy import plots

    with pytest.raises(ValueError, match="unknown figures"):
        plots.redraw(Path("."), Path("."), ("fig99.png",))
