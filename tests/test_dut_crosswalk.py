"""Crosswalk inference on synthetic crossings with a known band, and on the shared DUT zip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pasmap.datasets.crosswalk import CrosswalkInferenceConfig, crossing_events, infer_crosswalk
from pasmap.datasets.dut import infer_dut_crosswalk, load_dut
from pasmap.errors import DataFormatError
from pasmap.geometry import wrap_angle


def _scene(rotation_rad: float = 0.0, seed: int = 0):
    """A road along +y at x = 30 (lanes 29-32), crossings uniform in y = 16-22, plus decoys."""
    rng = np.random.default_rng(seed)
    cars = []
    for lane_x, heading in ((29.5, np.pi / 2), (32.0, -np.pi / 2)):
        y = np.linspace(0.0, 40.0, 200)
        if heading < 0:
            y = y[::-1]
        cars.append((np.column_stack([np.full_like(y, lane_x), y]), np.full(y.size, heading), np.full(y.size, 3.0)))
    peds = []
    for cross_y in np.linspace(16.0, 22.0, 61):  # the band: 6 m wide, centre 19
        x = np.linspace(24.0, 37.0, 80)
        if rng.random() < 0.5:
            x = x[::-1]
        peds.append(np.column_stack([x, cross_y + rng.normal(0, 0.1, x.size)]))
    for cross_y in (30.0, 31.0, 5.0):  # a few crossings elsewhere
        peds.append(np.column_stack([np.linspace(24.0, 37.0, 80), np.full(80, cross_y)]))
    peds.append(np.column_stack([np.full(50, 25.0), np.linspace(10.0, 30.0, 50)]))  # walks along the kerb
    c, s = np.cos(rotation_rad), np.sin(rotation_rad)
    rot = np.array([[c, s], [-s, c]])  # row vectors: p @ rot rotates by +rotation
    cars = [(xy @ rot, wrap_angle(h + rotation_rad), v) for xy, h, v in cars]
    peds = [p @ rot for p in peds]
    return cars, peds, rot


@pytest.mark.parametrize("rotation_deg", [0.0, 30.0, -75.0])
def test_recovers_known_band(rotation_deg: float) -> None:
    rotation = np.radians(rotation_deg)
    cars, peds, rot = _scene(rotation)
    estimate = infer_crosswalk([c[0] for c in cars], [c[1] for c in cars], [c[2] for c in cars], peds)
    cw = estimate.crosswalk
    centre = np.asarray(cw.center_xy_m) @ rot.T  # back to the unrotated scene
    assert centre[1] == pytest.approx(19.0, abs=0.3)
    assert centre[0] == pytest.approx(30.75, abs=0.6)  # middle of the lanes
    assert cw.width_m == pytest.approx(0.8 * 6.0, abs=0.5)  # central 80% of a uniform 6 m band
    # centre line across the road (along x before rotation), road axis along y
    assert abs(np.sin(cw.line_heading_rad - rotation)) < 0.05
    assert abs(np.sin(estimate.road_heading_rad - (np.pi / 2 + rotation))) < 0.05
    assert estimate.in_band.sum() >= 0.75 * 61
    assert estimate.crossing_along_m.size == 61 + 3  # the kerb walker is not a crossing


def test_crossing_events_counts_each_traversal() -> None:
    there_and_back = np.column_stack([np.r_[np.linspace(0, 10, 20), np.linspace(10, 0, 20)], np.full(40, 2.0)])
    points, direction = crossing_events([there_and_back], np.array([1.0, 0.0]), (3.0, 7.0))
    assert points.shape == (2, 2)
    assert np.allclose(points[:, 1], 2.0) and np.all(np.abs(points[:, 0] - 5.0) < 0.6)
    assert np.cos(direction[0]) > 0.99 and np.cos(direction[1]) < -0.99


def test_too_few_crossings_or_no_cars_is_an_error() -> None:
    cars, peds, _ = _scene()
    with pytest.raises(DataFormatError, match="pedestrian crossings"):
        infer_crosswalk(
            [c[0] for c in cars],
            [c[1] for c in cars],
            [c[2] for c in cars],
            peds[:2],
            CrosswalkInferenceConfig(min_crossings=5),
        )
    with pytest.raises(DataFormatError, match="no moving vehicles"):
        infer_crosswalk([cars[0][0]], [cars[0][1]], [np.zeros(200)], peds)
    with pytest.raises(ValueError, match="band_quantiles"):
        CrosswalkInferenceConfig(band_quantiles=(0.9, 0.1))


@pytest.mark.realdata
def test_shared_zip_band_matches_protocol(dut_zip: Path) -> None:
    estimate = infer_dut_crosswalk(load_dut(dut_zip, scene="intersection"))
    cw = estimate.crosswalk
    # PROTOCOLS.md: most pedestrians cross the north leg at Y = 16.0-22.6 (median 18.7)
    assert 17.5 < cw.center_xy_m[1] < 20.0
    assert 28.0 < cw.center_xy_m[0] < 35.0
    assert 3.0 < cw.width_m < 7.5
    assert abs(np.sin(cw.line_heading_rad)) < np.sin(np.radians(10))
    assert estimate.in_band.sum() > 120
