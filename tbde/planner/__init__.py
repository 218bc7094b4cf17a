"""The deployable planner API: every method behind one call (maps and poses in metres in, goals out)."""

from tbde.planner.api import ExplorationPlanner, TeamMessages
from tbde.planner.occupancy import OccupancyGrid

__all__ = ["ExplorationPlanner", "OccupancyGrid", "TeamMessages"]
