"""Gymnasium environment over ExplorationWorld (a thin layer over `tbde.envs.core`; no torch).

Importing `tbde.envs` registers ``"tbde/MultiRobotExploration-v0"``::

    import gymnasium, tbde.envs
    env = gymnasium.make("tbde/MultiRobotExploration-v0", map_seed=3, n_robots=2, comm_range_m=5.0)
    obs, info = env.reset(seed=0)

One step is one decision step of the world (`ExplorationWorld.step`): the acting robots (those
asking for a goal) each get a frontier target cell, then simulated time runs until some robot
asks again or the episode ends.
"""

from __future__ import annotations

import dataclasses
import functools

import gymnasium
import numpy as np
from gymnasium import spaces

from tbde.envs.core import ExplorationCore, MapSource
from tbde.envs.observation import AGE_CAP_S
from tbde.world.cells import FREE
from tbde.world.config import WorldConfig
from tbde.world.map_files import load_map
from tbde.world.maps import random_map
from tbde.world.world import ExplorationWorld

ENV_ID = "tbde/MultiRobotExploration-v0"


# ---------------------------------------------------------------------------------------------- Gymnasium
class MultiRobotExplorationEnv(gymnasium.Env):
    """Gymnasium env: one step = one decision step of the team.

    Observation (a flat Dict of numpy arrays, n = n_robots, map H x W):
    ``local_map`` uint8 (n, H, W) each robot's map (unknown 0 / obstacle 100 / free 200);
    ``cell`` int64 (n, 2) each robot's cell; ``teammate_cell`` / ``teammate_goal`` int64 (n, n, 2)
    what robot i last heard of robot j (-1: never heard / no goal); ``teammate_age`` float32 (n, n)
    seconds since (capped at AGE_CAP_S = 1e4 for never); ``action_mask`` bool (n, H*W) True on
    an acting robot's frontier target cells, and for a non-acting robot a single True at its own
    cell (a placeholder); ``acting`` bool (n,); ``decision_age`` float32 (n,) seconds since each
    robot chose its goal; the server's ``global_map`` uint8 (H, W), ``cells`` int64 (n, 2) and
    ``goals`` int64 (n, 2). With ``distances=True`` also the planner's
    path lengths in cells: ``target_distance`` float32 (n, H*W) from each acting robot to each of
    its targets (0 elsewhere), and ``goal_distance`` float32 (n, 1) still to travel to each goal.

    Action: MultiDiscrete([H*W] * n), one flat cell index per robot; non-acting robots' entries
    are ignored. An acting robot's cell outside its mask raises ValueError
    (``invalid_action="raise"``, the default) or is replaced by its nearest target
    (``invalid_action="nearest"``, listed in ``info["replaced"]``).

    Reward: the team reward. Info: ``reward_terms`` (dict), ``elapsed_s``, ``decisions``,
    ``acting``, ``coverage``, ``replaced``; once the episode ends also ``metrics``
    (`EpisodeMetrics.summary()`).

    Map source, one of: ``maps`` (GridMap, list, or ``seed -> GridMap``); ``map_file``
    (`load_map`); ``map_seed`` (a fixed `random_map(map_seed, size=map_size)`); none of them: a
    new `random_map(seed, size=map_size)` every episode, seed drawn from the env's generator.
    World settings: ``config`` (WorldConfig) and/or WorldConfig fields as keywords (they win).
    """

    metadata = {"render_modes": []}

    def __init__(self, maps: MapSource | None = None, config: WorldConfig | None = None, *,
                 map_seed: int | None = None, map_size: int = 222, map_file: str | None = None,
                 map_resolution: float | None = None, invalid_action: str = "raise",
                 distances: bool = False, **world):
        if sum(x is not None for x in (maps, map_seed, map_file)) > 1:
            raise ValueError("give at most one of maps, map_seed and map_file")
        if invalid_action not in ("raise", "nearest"):
            raise ValueError(f"invalid_action must be 'raise' or 'nearest', got {invalid_action!r}")
        if config is not None and not isinstance(config, WorldConfig):
            config = WorldConfig.from_dict(dict(config))
        if world:
            known = {f.name for f in dataclasses.fields(WorldConfig)}
            for key in world:
                if key not in known:  # a TypeError, as Python's own (torchrl's GymEnv relies on it)
                    raise TypeError(f"MultiRobotExplorationEnv.__init__() got an unexpected keyword argument "
                                    f"{key!r}; world settings are the WorldConfig fields {sorted(known)}")
            base = config.to_dict() if config is not None else {}
            config = WorldConfig.from_dict({**base, **world})
        if maps is None:
            if map_file is not None:
                maps = load_map(map_file, map_resolution)
            elif map_seed is not None:
                maps = random_map(map_seed, size=map_size, **_res(map_resolution))
            else:
                maps = functools.partial(random_map, size=map_size, **_res(map_resolution))
        self.invalid_action = invalid_action
        self.distances = bool(distances)
        self.core = ExplorationCore(maps, config)
        self.config = self.core.config
        n, h, w = self.core.n, self.core.h, self.core.w
        self.n_robots = n
        hi = np.array([h - 1, w - 1], dtype=np.int64)
        self.observation_space = spaces.Dict({
            "local_map": spaces.Box(0, FREE, (n, h, w), dtype=np.uint8),
            "cell": spaces.Box(0, np.broadcast_to(hi, (n, 2)).copy(), (n, 2), dtype=np.int64),
            "teammate_cell": spaces.Box(-1, np.broadcast_to(hi, (n, n, 2)).copy(), (n, n, 2), dtype=np.int64),
            "teammate_goal": spaces.Box(-1, np.broadcast_to(hi, (n, n, 2)).copy(), (n, n, 2), dtype=np.int64),
            "teammate_age": spaces.Box(0.0, AGE_CAP_S, (n, n), dtype=np.float32),
            "decision_age": spaces.Box(0.0, AGE_CAP_S, (n,), dtype=np.float32),
            # bool Boxes, not MultiBinary: torchrl 0.15's GymEnv cannot convert a 2-D MultiBinary
            # (it calls Binary(space.n) with the shape tuple), and a bool Box matches the data's dtype.
            "action_mask": spaces.Box(0, 1, (n, h * w), dtype=np.bool_),
            "acting": spaces.Box(0, 1, (n,), dtype=np.bool_),
            "global_map": spaces.Box(0, FREE, (h, w), dtype=np.uint8),
            "cells": spaces.Box(0, np.broadcast_to(hi, (n, 2)).copy(), (n, 2), dtype=np.int64),
            "goals": spaces.Box(-1, np.broadcast_to(hi, (n, 2)).copy(), (n, 2), dtype=np.int64),
            # a shortest path visits each cell at most once, each step <= sqrt(2) cells: < 2 H W
            **({
                "target_distance": spaces.Box(0.0, 2.0 * h * w, (n, h * w), dtype=np.float32),
                "goal_distance": spaces.Box(0.0, 2.0 * h * w, (n, 1), dtype=np.float32),
            } if self.distances else {}),
        })
        self.action_space = spaces.MultiDiscrete([h * w] * n)

    @property
    def world(self) -> ExplorationWorld | None:
        """The world of the current episode (its `metrics()` stay available after the end)."""
        return self.core.world

    def _obs(self) -> dict[str, np.ndarray]:
        obs = self.core.observe(self.distances)
        obs["acting"] = obs["acting"][:, 0]
        obs["decision_age"] = obs["decision_age"][:, 0]
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.core.rng = self.np_random  # one Generator: gymnasium's, seeded by reset(seed=...)
        world = self.core.reset()
        obs = self._obs()
        info = {"acting": obs["acting"].copy(), "coverage": world.coverage()}
        return obs, info

    def step(self, action):
        result, replaced = self.core.step(action, self.invalid_action)
        obs = self._obs()
        world = self.core.world
        info = {
            "reward_terms": dict(result.reward_terms), "elapsed_s": result.elapsed_s,
            "decisions": result.decisions, "acting": obs["acting"].copy(), "coverage": world.coverage(),
            "replaced": replaced,
        }
        if world.done:
            info["metrics"] = world.metrics().summary()
        return obs, float(result.reward), bool(result.terminated), bool(result.truncated), info


def _res(resolution: float | None) -> dict:
    return {} if resolution is None else {"resolution": resolution}


def register() -> None:
    """Register ``"tbde/MultiRobotExploration-v0"`` with Gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="tbde.envs.gym_env:MultiRobotExplorationEnv")
