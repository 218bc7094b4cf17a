"""One decision's worth of what the team knows, with the read side of `ExplorationWorld` that methods use.

Every method decides through `method.goals(world)` on an `ExplorationWorld`; a `DecisionSnapshot` answers the
same queries (`tbde.world.queries.DecisionQueries`: asking, targets, view, local_map, cells, teammates, ...)
from maps and poses given from outside (a physics simulator, a ROS node), so every method, classical or
learned, runs unchanged behind the planner.
"""

from __future__ import annotations

import numpy as np

from tbde.world.config import WorldConfig
from tbde.world.frontiers import FrontierTargets
from tbde.world.queries import HEARD_AGE, HEARD_CELL, HEARD_GOAL, robot_view
from tbde.world.types import GoalError, RobotView


class DecisionSnapshot:
    """`tbde.world.queries.DecisionQueries` over given state; cells are the world's (row, col).

    ``maps`` uint8 (n, H, W) in the world's encoding; ``cells`` int64 (n, 2); ``heard_cell`` / ``heard_goal``
    int64 (n, n, 2), -1 where never heard or no goal; ``heard_age_s`` (n, n), inf where never heard (0 on the
    diagonal); ``targets`` {asking robot: FrontierTargets}; ``goals`` int64 (n, 2) the current goals (-1:
    none); ``decision_age_s`` (n,) seconds since each robot last chose.
    """

    done = False

    def __init__(self, maps, cells, heard_cell, heard_goal, heard_age_s, targets: dict[int, FrontierTargets],
                 goals, decision_age_s, config: WorldConfig, resolution: float, time_s: float,
                 remaining_path=None):
        self._maps = maps
        self.n, self.h, self.w = maps.shape
        self._cells = cells
        self._heard = (heard_cell, heard_goal, heard_age_s)
        self._targets = targets
        self._goals = goals
        self._decision_age = decision_age_s
        self._remaining = np.zeros(self.n) if remaining_path is None else remaining_path
        self.config = config
        self.resolution = float(resolution)
        self.time_s = float(time_s)
        self._global = maps.max(axis=0)  # the critics' server map: what anyone knows (methods never read it)

    @property
    def asking(self) -> list[int]:
        return sorted(self._targets)

    def targets(self, robot: int) -> FrontierTargets:
        if robot not in self._targets:
            raise GoalError(f"robot {robot} is not asking for a goal (asking: {self.asking})")
        return self._targets[robot]

    def local_map(self, robot: int) -> np.ndarray:
        """Robot's map in the world's encoding (read-only view)."""
        view = self._maps[robot].view()
        view.setflags(write=False)
        return view

    def view(self, robot: int) -> RobotView:
        """Everything an asking robot knows (see RobotView)."""
        return robot_view(self, robot)

    @property
    def global_map(self) -> np.ndarray:
        return self._global

    def cells(self) -> np.ndarray:
        return self._cells.copy()

    def goals(self) -> np.ndarray:
        return self._goals.copy()

    def teammates(self, robot: int) -> dict[str, np.ndarray]:
        cell, goal, age = self._heard
        return {HEARD_CELL: cell[robot].copy(), HEARD_GOAL: goal[robot].copy(), HEARD_AGE: age[robot].copy()}

    def decision_age_s(self) -> np.ndarray:
        return self._decision_age.copy()

    def remaining_path(self) -> np.ndarray:
        return self._remaining.copy()
