"""Run one exploration episode with a classical method."""

from __future__ import annotations

from tbde.world.world import EpisodeMetrics, ExplorationWorld


def run_episode(world: ExplorationWorld, method, seed: int | None = None, starts=None) -> EpisodeMetrics:
    """Reset `world` and let `method` choose every goal until the episode ends."""
    world.reset(seed=seed, starts=starts)
    method.reset(world.n)
    while not world.done:
        world.step(method.goals(world))
    return world.metrics()
