"""Random frontier: a uniformly random target (a lower bound for every method)."""

from __future__ import annotations

import numpy as np

from tbde.methods.base import Method
from tbde.world.world import RobotView


class RandomFrontier(Method):
    """Each robot picks one of its targets uniformly at random.

    Every robot draws from its own generator, seeded from (`seed`, robot index), so a robot's
    draws never depend on how often its teammates decided (nothing is shared between robots).
    `reset` re-seeds the generators, so an episode run with the same world seed and the same
    method seed is reproduced exactly.
    """

    name = "random_frontier"

    def __init__(self, seed: int = 0):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self.seed = int(seed)
        self._rngs: dict[int, np.random.Generator] = {}

    def reset(self, n_robots: int) -> None:
        self._rngs = {i: self._rng(i) for i in range(n_robots)}

    def _rng(self, robot: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, robot])

    def choose(self, view: RobotView, fresh: dict[int, int]) -> int:
        rng = self._rngs.get(view.robot)
        if rng is None:  # used without reset()
            rng = self._rngs[view.robot] = self._rng(view.robot)
        return int(view.targets.cells[int(rng.integers(len(view.targets)))])
