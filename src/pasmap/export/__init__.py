"""Export of online mapping results: Foxglove MCAP and GIF animations.

The only place in pasmap that knows these formats; the core never imports this package. The
writers import their libraries (foxglove-sdk, matplotlib) only when called.
"""

from pasmap.export.animation_plots import replay_extent_m, write_replay_gif
from pasmap.export.foxglove_mcap import TOPICS, write_replay_mcap
from pasmap.export.replay_data import Box, ReplayStep

__all__ = ["TOPICS", "Box", "ReplayStep", "replay_extent_m", "write_replay_gif", "write_replay_mcap"]
