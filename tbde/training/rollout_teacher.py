"""A teacher for the warm start that looks ahead: a classical method improved by one-step rollouts.

At each decision the asking robot tries the base method's best few targets; for each, a copy of the
world is given that goal (the robots still to choose in the round take the base method's goals) and
run to the end of the episode with the base method choosing every goal; the target whose rollout
finishes first is the label; another target replaces the base method's choice only if it finishes
``margin`` (a share of the base choice's time) sooner, so near-ties, which the learner cannot tell
apart without the ground truth, keep the base method's label. This is one step of policy
improvement, the rollout algorithm of approximate dynamic programming (Bertsekas, Tsitsiklis & Wu,
"Rollout algorithms for combinatorial optimization", 1997). The world is deterministic, so each
rollout is the exact time the base method would finish in after that goal; the teacher is not
guaranteed to be faster than the base method over a whole episode (that needs a sequentially
consistent base), only measured so (docs/results.md).

The rollouts run on the ground truth, so the teacher is privileged: it labels training decisions
only. The learner that imitates it still sees only what its robot knows.
"""

from __future__ import annotations

import copy

import numpy as np

from tbde.methods.base import Method
from tbde.world.world import ExplorationWorld


class RolloutTeacher(Method):
    """``base`` improved by rolling out its ``width`` best targets per decision to the episode's end."""

    def __init__(self, base: Method, width: int, margin: float = 0.0):
        if int(width) < 1:
            raise ValueError(f"width must be >= 1 (targets rolled out per decision), got {width!r}")
        if not 0.0 <= margin < 1.0:
            raise ValueError(f"margin must be in [0, 1) (a share of the base choice's time), got {margin!r}")
        self.base, self.width, self.margin = base, int(width), float(margin)
        self.name = f"rollout_{base.name}"
        self.rollouts = 0  # episodes simulated so far (the teacher's cost)

    def reset(self, n_robots: int) -> None:
        self.base.reset(n_robots)

    def _tries(self, view, fresh: dict[int, int]) -> np.ndarray:
        """The targets to roll out: the base method's choice first, then its next best (by its
        utilities where it has them, else the nearest by path)."""
        cells = np.asarray(view.targets.cells)
        first = int(self.base.choose(view, fresh))
        if hasattr(self.base, "utilities"):
            order = np.argsort(-np.asarray(self.base.utilities(view, fresh)), kind="stable")
        else:
            order = np.argsort(np.asarray(view.targets.distances), kind="stable")
        ranked = [first] + [int(cells[i]) for i in order if int(cells[i]) != first]
        return np.array(ranked[: self.width], dtype=np.int64)

    def _finish_time(self, world: ExplorationWorld, goals: dict[int, int]) -> float:
        twin, base = world.clone(), copy.deepcopy(self.base)  # a base with memory keeps its own
        for robot in twin.asking:  # the robots not yet decided in this round take the base's goals
            if robot not in goals:
                view = twin.view(robot)
                goals[robot] = int(base.choose(view, {j: g for j, g in goals.items()
                                                           if view.in_contact[j]}))
        twin.step(goals)
        while not twin.done:
            twin.step(base.goals(twin))
        self.rollouts += 1
        m = twin.metrics()
        return m.time_s if m.outcome == "completed" else float("inf")

    def goals(self, world: ExplorationWorld) -> dict[int, int]:
        if not isinstance(world, ExplorationWorld):
            raise TypeError("the rollout teacher rolls out on the ground truth: it needs the world")
        chosen: dict[int, int] = {}
        for robot in world.asking:
            view = world.view(robot)
            fresh = {j: g for j, g in chosen.items() if view.in_contact[j]}
            best, best_time, bar = None, float("inf"), float("inf")
            for cell in self._tries(view, fresh):
                t = self._finish_time(world, {**chosen, robot: int(cell)})
                if best is None:  # the base method's choice: another must beat it by the margin
                    best, best_time, bar = int(cell), t, t * (1.0 - self.margin) - 1e-9
                elif t < min(best_time - 1e-9, bar):
                    best, best_time = int(cell), t
            chosen[robot] = best
        return chosen
