"""The exploration world: maps, LiDAR, planning, frontiers, dynamics and ExplorationWorld.

numpy, OpenCV and numba only: nothing here imports torch, gymnasium or any policy.
"""

from tbde.config import ConfigError
from tbde.world.config import RewardWeights, WorldConfig
from tbde.world.map_files import load_map, save_map
from tbde.world.maps import GridMap, MapError, random_map
from tbde.world.world import (
    EpisodeMetrics,
    ExplorationWorld,
    GoalError,
    PlacementError,
    RobotView,
    StepResult,
)

__all__ = [
    "ConfigError", "EpisodeMetrics", "ExplorationWorld", "GoalError", "GridMap", "MapError", "PlacementError",
    "RewardWeights", "RobotView", "StepResult", "WorldConfig", "load_map", "random_map", "save_map",
]
