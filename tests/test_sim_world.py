"""Line of sight and contact geometry of the simulator against hand-made configurations."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.geometry import Rectangle
from pasmap.sim import SceneConfig
from pasmap.sim.world import (
    disc_visible,
    disc_visible_scalar,
    driver_eye_xy,
    rectangle_disc_overlap,
    segment_hits_box_scalar,
    segments_hit_rectangle,
)

BOX = Rectangle(0.0, 0.0, 2.0, 1.0)  # x in [-1, 1], y in [-0.5, 0.5]


@pytest.mark.parametrize(
    ("start", "end", "hit"),
    [
        ((-3, 0), (3, 0), True),  # straight through
        ((-3, 2), (3, 2), False),  # parallel, above
        ((-3, 0.5), (3, 0.5), True),  # grazing the top edge counts
        ((0, 0), (0.1, 0.1), True),  # wholly inside
        ((-3, -3), (-2, 3), False),  # passes left of it
        ((-3, 0), (-1.5, 0), False),  # stops short
        ((2, 2), (0, 0.4), True),  # ends inside
        ((0, 3), (0, -3), True),  # vertical through
        ((1.5, 3), (1.5, -3), False),  # vertical beside
    ],
)
def test_segment_vs_rectangle_hand_cases(start, end, hit) -> None:
    assert bool(segments_hit_rectangle(np.array(start, float), np.array(end, float), BOX)) is hit
    assert segment_hits_box_scalar(*start, *end, -1.0, 1.0, -0.5, 0.5) is hit


def test_rotated_rectangle() -> None:
    rect = Rectangle(0.0, 0.0, 4.0, 0.2, np.pi / 2)  # a thin wall along y
    assert segments_hit_rectangle(np.array([-1.0, 1.5]), np.array([1.0, 1.5]), rect)
    assert not segments_hit_rectangle(np.array([-1.0, 2.5]), np.array([1.0, 2.5]), rect)


def test_scalar_and_vectorised_forms_agree() -> None:
    rng = np.random.default_rng(0)
    start = rng.uniform(-3, 3, (2000, 2))
    end = rng.uniform(-3, 3, (2000, 2))
    vec = segments_hit_rectangle(start, end, BOX)
    scalar = [segment_hits_box_scalar(*s, *e, -1.0, 1.0, -0.5, 0.5) for s, e in zip(start, end, strict=True)]
    assert np.array_equal(vec, scalar)
    assert 0.1 < vec.mean() < 0.9
    eye = rng.uniform(-4, 4, (500, 2))
    centre = rng.uniform(-4, 4, (500, 2))
    vis = disc_visible(eye, centre, 0.3, [BOX])
    vis_s = [disc_visible_scalar(*e, *c, 0.3, [(-1.0, 1.0, -0.5, 0.5)]) for e, c in zip(eye, centre, strict=True)]
    assert np.array_equal(vis, vis_s)


def test_pedestrian_behind_bus_stop_is_hidden_and_at_the_kerb_visible() -> None:
    scene = SceneConfig()
    bus = scene.bus_stop()
    eye = driver_eye_xy(40.0, scene.right_lane_center_y_m, 0.0, scene.driver_eye_offset_m)
    assert eye == pytest.approx([39.7, -1.4])
    behind = np.array([scene.bus_stop_center_x_m + 0.5, scene.bus_stop_back_y_m - 0.4])
    at_kerb = np.array([59.5, scene.right_kerb_y_m - 0.4])
    assert not disc_visible(eye, behind, 0.3, [bus])
    assert disc_visible(eye, at_kerb, 0.3, [bus])
    assert disc_visible(eye, behind, 0.3, [])  # nothing else blocks the view


def test_disc_seen_by_its_rim_counts_as_visible() -> None:
    eye, centre = np.array([-5.0, 0.0]), np.array([3.0, 0.6])
    assert segments_hit_rectangle(eye, centre, BOX)  # the centre is hidden
    assert disc_visible(eye, centre, 0.5, [BOX])  # the upper rim is not
    assert not disc_visible(eye, centre, 0.1, [BOX])


def test_rectangle_disc_overlap() -> None:
    car = np.array([0.0, 0.0])
    assert rectangle_disc_overlap(car, 0.0, 4.5, 1.8, np.array([2.4, 0.0]), 0.3)
    assert not rectangle_disc_overlap(car, 0.0, 4.5, 1.8, np.array([2.6, 0.0]), 0.3)
    assert not rectangle_disc_overlap(car, 0.0, 4.5, 1.8, np.array([0.0, 1.25]), 0.3)
    assert rectangle_disc_overlap(car, np.pi / 2, 4.5, 1.8, np.array([0.0, 2.4]), 0.3)
