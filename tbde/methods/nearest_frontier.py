"""Nearest frontier (Yamauchi, 1998): go to the frontier target with the shortest path."""

from __future__ import annotations

from tbde.methods.base import Method
from tbde.world.world import RobotView


class NearestFrontier(Method):
    """Each robot picks the target with the shortest path in its own map.

    Reference: B. Yamauchi, "Frontier-based exploration using multiple robots", Agents 1998.
    The shortest-path search stops at the nearest target; ties go to the lowest cell index.
    """

    name = "nearest_frontier"

    def choose(self, view: RobotView, fresh: dict[int, int]) -> int:
        return int(view.targets.cells[view.targets.nearest()])
