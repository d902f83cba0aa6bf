"""Replay export: the MCAP reads back with the mcap library; the GIF is an animation."""

from __future__ import annotations

import numpy as np
import pytest

from pasmap.errors import PasmapError
from pasmap.export import TOPICS, Box, ReplayStep, write_replay_gif, write_replay_mcap
from pasmap.grid import GridGeometry


def _steps(n: int = 5) -> list[ReplayStep]:
    geometry = GridGeometry((-4.0, -3.0), 1.0, (6, 8))
    steps = []
    for k in range(n):
        fused = np.full(geometry.shape, 0.5)
        fused[2, 3] = 0.1 * k
        boxes = (
            Box("car", 5.0 + k, 0.0, 0.0, 4.5, 1.8, "vehicle"),
            Box("ped", 8.0, 3.0, 0.0, 0.6, 0.6, "pedestrian_truth"),
            Box("shelter", 10.0, 5.0, 0.0, 6.0, 1.5, "static"),
        )
        steps.append(
            ReplayStep(
                k / 10,
                Box("ego", float(k), 0.0, 0.1 * k, 4.5, 1.8, "ego"),
                geometry,
                np.full(geometry.shape, 0.5),
                fused,
                boxes,
            )
        )
    return steps


def test_mcap_reads_back_with_schemas_one_message_per_step_and_increasing_times(tmp_path):
    from mcap.reader import make_reader

    steps = _steps()
    path = write_replay_mcap(tmp_path / "replay.mcap", steps)
    by_topic: dict[str, list[int]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        assert schemas == TOPICS
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append(message.log_time)
    assert set(by_topic) == set(TOPICS)
    for times in by_topic.values():
        assert len(times) == len(steps)
        assert all(b > a for a, b in zip(times, times[1:], strict=False))


def test_mcap_grid_payload_holds_the_map(tmp_path):
    from mcap.reader import make_reader

    steps = _steps(3)
    path = write_replay_mcap(tmp_path / "replay.mcap", steps)
    with open(path, "rb") as f:
        payloads = [m.data for _, ch, m in make_reader(f).iter_messages(topics=["/map/fused"])]
    assert len(payloads) == 3
    # A protobuf bytes field stores the raw float32 cells, rows from the lower-left corner.
    for step, payload in zip(steps, payloads, strict=True):
        assert np.ascontiguousarray(step.fused, dtype=np.float32).tobytes() in payload
    assert steps[1].fused.astype(np.float32).tobytes() not in payloads[2]


def test_mcap_refuses_time_going_backwards(tmp_path):
    steps = _steps(3)
    with pytest.raises(PasmapError):
        write_replay_mcap(tmp_path / "r.mcap", [steps[1], steps[0]])


def test_gif_is_an_animation(tmp_path):
    from PIL import Image

    path = write_replay_gif(tmp_path / "replay.gif", _steps(4), max_frames=4)
    with Image.open(path) as image:
        assert image.format == "GIF" and image.n_frames == 4


def test_gif_view_follows_the_moving_boxes_not_the_statics():
    from pasmap.export import replay_extent_m

    steps = _steps(3)  # maps cover x -4..4, y -3..3; car at x 5-7, pedestrian at (8, 3), shelter at (10, 5)
    x0, x1, y0, y1 = replay_extent_m(steps, pad_m=1.0)
    # Clipped to the maps (the car and the pedestrian lie beyond their right edge).
    assert (x0, x1, y0, y1) == (-1.0, 4.0, -1.0, 3.0)
    x0, x1, y0, y1 = replay_extent_m(steps, pad_m=100.0)
    assert (x0, x1, y0, y1) == (-4.0, 4.0, -3.0, 3.0)


def test_gif_frame_is_filled_by_the_maps_not_by_margins(tmp_path):
    from PIL import Image

    geometry = GridGeometry((-20.0, -10.0), 1.0, (20, 40))
    full = np.ones(geometry.shape)  # every cell certainly occupied: the maps are solid black
    steps = [
        ReplayStep(
            k / 10,
            Box("ego", -15.0 + k, 0.0, 0.0, 4.5, 1.8, "ego"),
            geometry,
            full,
            full,
            (Box("car", 10.0, 0.0, 0.0, 4.5, 1.8, "vehicle"),),
        )
        for k in range(3)
    ]
    path = write_replay_gif(tmp_path / "r.gif", steps, max_frames=3, title="hand-made")
    with Image.open(path) as image:
        frame = np.asarray(image.convert("RGB"), dtype=float)
    drawn = frame.min(axis=2) < 200  # anything but the white figure background
    rows, cols = np.nonzero(drawn)
    height, width = drawn.shape
    # Title, maps, colour bar and legend reach within 10% of every edge (the old layout left
    # 28-32% blank above and below), and the two maps alone cover over 40% of the frame.
    assert rows.min() < 0.1 * height and rows.max() > 0.9 * height
    assert cols.min() < 0.1 * width and cols.max() > 0.9 * width
    assert (frame.mean(axis=2) < 40).mean() > 0.4


def test_gif_is_deterministic(tmp_path):
    first = write_replay_gif(tmp_path / "a.gif", _steps(3), max_frames=3, title="t").read_bytes()
    assert write_replay_gif(tmp_path / "b.gif", _steps(3), max_frames=3, title="t").read_bytes() == first
