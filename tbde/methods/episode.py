"""Run one exploration episode with a classical method."""

from __future__ import annotations

from collections.abc import Callable

from tbde.world.world import EpisodeMetrics, ExplorationWorld


def run_episode(world: ExplorationWorld, method, seed: int | None = None, starts=None,
                on_step: Callable[[ExplorationWorld, object], None] | None = None) -> EpisodeMetrics:
    """Reset `world` and let `method` choose every goal until the episode ends.

    `on_step(world, goals)`, if given, is called at every decision with the goals just chosen,
    before ``world.step`` applies them, and once more when the episode is over with goals None
    (e.g. to record video frames); it must only read the world.
    """
    world.reset(seed=seed, starts=starts)
    method.reset(world.n)
    while not world.done:
        goals = method.goals(world)
        if on_step is not None:
            on_step(world, goals)
        world.step(goals)
    if on_step is not None:
        on_step(world, None)
    return world.metrics()
