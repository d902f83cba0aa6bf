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
        steps.append(ReplayStep(k / 10, Box("ego", float(k), 0.0, 0.1 * k, 4.5, 1.8, "ego"), geometry, np.full(geometry.shape, 0.5), fused, boxes))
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
