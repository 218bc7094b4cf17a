"""The interface every exploration method implements: what a robot knows -> its goal."""

from __future__ import annotations

from tbde.world.queries import DecisionQueries
from tbde.world.types import RobotView


class Method:
    """A decentralized exploration method.

    `choose(view)` gets only what the deciding robot knows (`RobotView`) and returns a flat
    cell index, normally one of `view.targets.cells`. `reset(n_robots)` clears any memory at
    the start of an episode. `goals(world)` (the world or the planner's snapshot: any
    `DecisionQueries`) decides for every asking robot in turn; `fresh`
    holds the goals chosen earlier in the same round by robots in contact with the deciding one
    (they would have told it), so coordinated methods can take them into account.
    """

    name = "method"

    def reset(self, n_robots: int) -> None:
        """Forget everything from the previous episode."""

    def check_task(self, team_size: int, map_shape: tuple[int, int]) -> None:
        """Raise ValueError if this method cannot run a team of `team_size` on `map_shape` maps."""

    def choose(self, view: RobotView, fresh: dict[int, int]) -> int:
        raise NotImplementedError

    def goals(self, world: DecisionQueries) -> dict[int, int]:
        chosen: dict[int, int] = {}
        for robot in world.asking:
            view = world.view(robot)
            fresh = {j: g for j, g in chosen.items() if view.in_contact[j]}
            chosen[robot] = int(self.choose(view, fresh))
        return chosen
