"""Online occlusion mapping: per-frame measurements in, world-frame occupancy estimates out.

``pasmap.online`` sees only what a vehicle has (lidar ranges with their origin, the ego pose,
tracked agents with their noise); :func:`frames_from_episode` is the one adapter that renders
such frames from a simulated or recorded episode.
"""

from pasmap.online.adapter import frames_from_episode
from pasmap.online.config import MapperConfig
from pasmap.online.frames import SensorFrame, TrackedAgent, check_frame
from pasmap.online.mapper import DriverEvidence, MapEstimate, OcclusionMapper

__all__ = [
    "DriverEvidence",
    "MapEstimate",
    "MapperConfig",
    "OcclusionMapper",
    "SensorFrame",
    "TrackedAgent",
    "check_frame",
    "frames_from_episode",
]
