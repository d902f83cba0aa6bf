"""Reading world maps at the driver's cells, and the pieces ``reproduce online``, ``fit`` and ``replay`` share."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from pasmap.actionlets import WindowSpec
from pasmap.experiments.online_trials import mapper_config_of, study_config
from pasmap.grid import GridGeometry
from pasmap.lidar import CellState
from pasmap.online import MapEstimate, MapperConfig
from pasmap.online.driver_cells import driver_frame_probability, with_world_cell_states
from pasmap.pipeline import GridSpec, MappingConfig, map_episode
from pasmap.sim import StudyConfig, simulate_study

#: World grid resolution [m] and the log-odds either side of the boundary.
RES_M, HIGH, LOW = 0.5, 5.0, -5.0


@pytest.fixture(scope="module")
def batch():
    episode = simulate_study(StudyConfig(n_trials=8), seed=2)[0]
    return map_episode(episode, MappingConfig())


def _half_plane_estimates(batch):
    """Per step a world grid around the driver whose cells east of x = round(driver x) are occupied.

    The grid covers only part of the driver's grid (so some driver cells fall outside it); the
    boundary lies on a cell edge, so a point's cell is occupied exactly when the point's x >= x0.
    """
    estimates, boundaries = [], []
    for step in range(batch.time_s.size):
        x, y, _ = batch.driver_pose[step]
        x0 = float(round(x))
        geometry = GridGeometry((x0 - 10.0, float(round(y)) - 30.0), RES_M, (120, 40))
        east = geometry.cell_centers_xy_m()[..., 0] >= x0
        estimates.append(
            MapEstimate(
                time_s=float(batch.time_s[step]),
                geometry=geometry,
                log_odds=np.where(east, HIGH, LOW),
                standard_log_odds=np.where(east, LOW, HIGH),
                cell_states=np.where(east, CellState.OCCUPIED, CellState.FREE).astype(np.int8),
                drivers=(),
                ego_pose=(0.0, 0.0, 0.0),
            )
        )
        boundaries.append(x0)
    return estimates, boundaries


def _by_hand(batch, boundaries, inside_east, inside_west, outside):
    """Expected value at every driver cell of every valid step, the pose rotation written out."""
    centres = batch.geometry.cell_centers_xy_m()
    out, n_inside, n_outside = [], 0, 0
    for step in np.flatnonzero(batch.valid_step):
        x, y, h = batch.driver_pose[step]
        c, s = math.cos(h), math.sin(h)
        wx = x + c * centres[..., 0] - s * centres[..., 1]
        wy = y + s * centres[..., 0] + c * centres[..., 1]
        x0 = boundaries[step]
        y0 = float(round(y)) - 30.0
        inside = (wx >= x0 - 10.0) & (wx < x0 + 10.0) & (wy >= y0) & (wy < y0 + 60.0)
        out.append(np.where(inside, np.where(wx >= x0, inside_east, inside_west), outside))
        n_inside += int(inside.sum())
        n_outside += int((~inside).sum())
    assert n_inside > 0 and n_outside > 0  # both branches are exercised
    return np.array(out)


def test_driver_frame_probability_reads_the_world_cell_under_each_driver_cell(batch):
    estimates, boundaries = _half_plane_estimates(batch)
    high, low = 1.0 / (1.0 + math.exp(-HIGH)), 1.0 / (1.0 + math.exp(-LOW))
    fused = driver_frame_probability(estimates, batch)
    np.testing.assert_allclose(fused, _by_hand(batch, boundaries, high, low, 0.5), atol=1e-12)
    standard = driver_frame_probability(estimates, batch, which="standard")
    np.testing.assert_allclose(standard, _by_hand(batch, boundaries, low, high, 0.5), atol=1e-12)


def test_world_cell_states_replace_the_batch_states_on_valid_steps_only(batch):
    estimates, boundaries = _half_plane_estimates(batch)
    scored = with_world_cell_states(estimates, batch)
    valid = batch.valid_step
    expected = _by_hand(batch, boundaries, CellState.OCCUPIED, CellState.FREE, CellState.UNKNOWN)
    np.testing.assert_array_equal(scored.cell_states[valid], expected)
    np.testing.assert_array_equal(scored.cell_states[~valid], batch.cell_states[~valid])
    np.testing.assert_array_equal(scored.truth, batch.truth)  # everything else stays the batch's
    assert scored.cell_states is not batch.cell_states


def test_mapper_config_of_takes_the_saved_grid_and_window():
    extra = {
        "mapping": {
            "grid": {"ahead_m": 12.0, "half_width_m": 3.0, "resolution_m": 0.25},
            "window": {"window_s": 1.5, "n_samples": 7},
        }
    }
    config = mapper_config_of(extra, MapperConfig(mode="one_shot"))
    assert config.driver_grid == GridSpec(ahead_m=12.0, half_width_m=3.0, resolution_m=0.25)
    assert config.window == WindowSpec(window_s=1.5, n_samples=7)
    assert config.mode == "one_shot"  # the base's other options stay
    assert mapper_config_of({}) == MapperConfig()


def test_study_config_adds_traffic_only_when_cars_are_asked_for():
    plain, several = study_config(30)
    assert plain == StudyConfig(n_trials=30) and several is False
    busy, several = study_config(30, lead_cars=2, left_lane_cars=1)
    assert several is True and busy.n_trials == 30
    assert (busy.traffic.n_lead_cars, busy.traffic.n_left_lane_cars) == (2, 1)


#: Study packages: none imports another, and the shared modules and commands import none at module level.
STUDIES = ("occupancy", "dut", "sensor_models", "landmarks", "online", "driving")


def _pasmap_imports(path, top_level_only):
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {m for m in found if m.startswith("pasmap.experiments.")}


def _study_of(module):
    parts = module.split(".")
    return parts[2] if len(parts) > 2 and parts[2] in STUDIES else None


def test_online_sensor_models_and_the_commands_import_no_other_study():
    experiments = Path(__file__).resolve().parents[1] / "src" / "pasmap" / "experiments"
    for study in ("online", "sensor_models"):
        for path in (experiments / study).glob("*.py"):
            others = {_study_of(m) for m in _pasmap_imports(path, top_level_only=False)} - {None, study}
            assert not others, f"{path.name} of {study} imports {others}"
    for name in ("online_trials.py", "fit_occupancy.py", "replay.py"):
        path = experiments / name
        studies = {_study_of(m) for m in _pasmap_imports(path, top_level_only=True)} - {None}
        assert not studies, f"{name} imports {studies} at module level"
    # The one dispatch of a command to a study is replay --closed-loop, inside its functions.
    assert {_study_of(m) for m in _pasmap_imports(experiments / "replay.py", top_level_only=False)} - {None} == {
        "driving"
    }
