"""Write a replay as an MCAP file with the Foxglove SDK (the only module that knows its schemas).

Topics, one message per step each, logged at the step's time:

* ``/map/standard`` and ``/map/fused`` -- ``foxglove.Grid`` (one float32 field ``occupancy``,
  rows along +y from the grid's lower-left corner, in the ``world`` frame);
* ``/scene`` -- ``foxglove.SceneUpdate``: the ego, the tracked vehicles, the static obstacles
  (cubes) and the ground-truth pedestrians (cylinders); closed-loop replays add the planned stop
  point and the risk cells (cubes) and the step's texts (the ego's speed and plan) above the ego;
* ``/tf`` -- ``foxglove.FrameTransform`` ``world -> ego``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pasmap.errors import PasmapError
from pasmap.export.replay_data import Box, ReplayStep

__all__ = ["TOPICS", "write_replay_mcap"]

TOPICS = {
    "/map/standard": "foxglove.Grid",
    "/map/fused": "foxglove.Grid",
    "/scene": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransform",
}

_COLOURS = {
    "ego": (0.2, 0.5, 1.0, 0.9),
    "vehicle": (1.0, 0.6, 0.1, 0.9),
    "static": (0.5, 0.5, 0.5, 0.8),
    "pedestrian_truth": (1.0, 0.1, 0.1, 0.9),
    "stop_point": (1.0, 0.0, 1.0, 0.9),
    "risk_cell": (1.0, 0.85, 0.0, 0.35),
}
_HEIGHT_M = {"ego": 1.5, "vehicle": 1.5, "static": 2.5, "pedestrian_truth": 1.8, "stop_point": 0.2, "risk_cell": 0.1}


def _log_time_ns(time_s: float, start_ns: int) -> int:
    return start_ns + int(round(time_s * 1e9))


def write_replay_mcap(path: str | Path, steps: Sequence[ReplayStep], start_ns: int = 1_700_000_000_000_000_000) -> Path:
    """Write ``steps`` to ``path`` (replaced if it exists).

    Parameters
    ----------
    path : str or Path
    steps : sequence of ReplayStep
        Strictly increasing times.
    start_ns : int
        Log time of ``time_s = 0`` [ns since the Unix epoch] (Foxglove shows wall-clock times).

    Returns
    -------
    Path
    """
    import foxglove
    from foxglove import channels, messages

    times = [s.time_s for s in steps]
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise PasmapError("replay steps must have strictly increasing times")
    out = Path(path)
    context = foxglove.Context()
    writer = foxglove.open_mcap(out, allow_overwrite=True, context=context)
    try:
        grid_channels = {
            "standard": channels.GridChannel("/map/standard", context=context),
            "fused": channels.GridChannel("/map/fused", context=context),
        }
        scene = channels.SceneUpdateChannel("/scene", context=context)
        tf = channels.FrameTransformChannel("/tf", context=context)
        field = messages.PackedElementField(
            name="occupancy", offset=0, type=messages.PackedElementFieldNumericType.Float32
        )

        def quaternion(yaw: float) -> messages.Quaternion:
            return messages.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

        def stamp(ns: int) -> messages.Timestamp:
            return messages.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

        def entity(box: Box, ns: int) -> messages.SceneEntity:
            r, g, b, a = _COLOURS.get(box.kind, (1.0, 1.0, 1.0, 0.8))
            h = _HEIGHT_M.get(box.kind, 1.5)
            pose = messages.Pose(
                position=messages.Vector3(x=box.x_m, y=box.y_m, z=h / 2), orientation=quaternion(box.heading_rad)
            )
            size = messages.Vector3(x=box.length_m, y=box.width_m, z=h)
            colour = messages.Color(r=r, g=g, b=b, a=a)
            metadata = [messages.KeyValuePair(key="kind", value=box.kind)]
            entity_id = f"{box.kind}/{box.box_id}"
            if box.kind == "pedestrian_truth":
                cylinder = messages.CylinderPrimitive(
                    pose=pose, size=size, bottom_scale=1.0, top_scale=1.0, color=colour
                )
                return messages.SceneEntity(
                    timestamp=stamp(ns), frame_id="world", id=entity_id, metadata=metadata, cylinders=[cylinder]
                )
            cube = messages.CubePrimitive(pose=pose, size=size, color=colour)
            return messages.SceneEntity(
                timestamp=stamp(ns), frame_id="world", id=entity_id, metadata=metadata, cubes=[cube]
            )

        for step in steps:
            ns = _log_time_ns(step.time_s, start_ns)
            geometry = step.geometry
            rows, cols = geometry.shape
            x0, y0 = geometry.origin_xy_m
            for name, values in (("standard", step.standard), ("fused", step.fused)):
                grid = messages.Grid(
                    timestamp=stamp(ns),
                    frame_id="world",
                    pose=messages.Pose(position=messages.Vector3(x=x0, y=y0, z=0.0), orientation=quaternion(0.0)),
                    column_count=cols,
                    cell_size=messages.Vector2(x=geometry.resolution_m, y=geometry.resolution_m),
                    row_stride=cols * 4,
                    cell_stride=4,
                    fields=[field],
                    data=np.ascontiguousarray(values, dtype=np.float32).tobytes(),
                )
                grid_channels[name].log(grid, log_time=ns)
            entities = [entity(step.ego, ns)] + [entity(b, ns) for b in step.boxes]
            if step.texts:
                text = messages.TextPrimitive(
                    pose=messages.Pose(
                        position=messages.Vector3(x=step.ego.x_m, y=step.ego.y_m, z=3.0), orientation=quaternion(0.0)
                    ),
                    billboard=True,
                    font_size=14.0,
                    scale_invariant=True,
                    color=messages.Color(r=1.0, g=1.0, b=1.0, a=1.0),
                    text="\n".join(step.texts),
                )
                entities.append(
                    messages.SceneEntity(
                        timestamp=stamp(ns),
                        frame_id="world",
                        id="ego/plan",
                        metadata=[messages.KeyValuePair(key="kind", value="plan")],
                        texts=[text],
                    )
                )
            scene.log(messages.SceneUpdate(entities=entities), log_time=ns)
            tf.log(
                messages.FrameTransform(
                    timestamp=stamp(ns),
                    parent_frame_id="world",
                    child_frame_id="ego",
                    translation=messages.Vector3(x=step.ego.x_m, y=step.ego.y_m, z=0.0),
                    rotation=quaternion(step.ego.heading_rad),
                ),
                log_time=ns,
            )
    finally:
        writer.close()
    return out
