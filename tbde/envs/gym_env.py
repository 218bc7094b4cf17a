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

from tbde.envs import keys as K
from tbde.envs.core import ExplorationCore, MapSource
from tbde.envs.schema import Entry, EnvOptions, Sizes, entries
from tbde.world.config import WorldConfig
from tbde.world.map_files import load_map
from tbde.world.maps import random_map
from tbde.world.world import ExplorationWorld

ENV_ID = "tbde/MultiRobotExploration-v0"


def entry_box(entry: Entry, sizes: Sizes, shape: tuple[int, ...] | None = None, dtype=None) -> spaces.Box:
    """The Gymnasium Box of one schema entry (``shape``: another shape of its trailing dimensions, e.g.
    one robot's rows; ``dtype``: another dtype with the same bounds)."""
    shape = entry.shape(sizes) if shape is None else shape
    if entry.bounded:
        low, high = entry.bounds(sizes, shape)
    else:
        low, high = -np.inf, np.inf
    return spaces.Box(low, high, shape, dtype=entry.dtype if dtype is None else dtype)


def gym_shape(entry: Entry, sizes: Sizes) -> tuple[int, ...]:
    """Its shape in the Gymnasium Dict: a per-robot flag or scalar (n, 1) is (n,) there."""
    shape = entry.shape(sizes)
    return shape[:1] if entry.per_agent and shape[1:] == (1,) else shape


# ---------------------------------------------------------------------------------------------- Gymnasium
class MultiRobotExplorationEnv(gymnasium.Env):
    """Gymnasium env: one step = one decision step of the team.

    Observation: a flat Dict of numpy arrays named as the entries of `tbde.envs.schema` (generated
    from it; n = n_robots, map H x W): ``local_map`` uint8 (n, H, W) each robot's map (unknown 0 /
    obstacle 100 / free 200); ``cell`` int64 (n, 2) each robot's cell; ``teammate_cell`` /
    ``teammate_goal`` int64 (n, n, 2) what robot i last heard of robot j (-1: never heard / no goal);
    ``teammate_age`` float32 (n, n) seconds since (capped at AGE_CAP_S = 1e4 for never);
    ``action_mask`` bool (n, H*W) True on an acting robot's frontier target cells, and for a
    non-acting robot a single True at its own cell (a placeholder); ``acting`` bool (n,);
    ``decision_age`` float32 (n,) seconds since each robot chose its goal; the server's
    ``global_map`` uint8 (H, W), ``cells`` int64 (n, 2) and ``goals`` int64 (n, 2) (critic-only
    entries: a policy must not read them). With ``distances=True`` also the planner's path lengths in
    cells: ``target_distance`` float32 (n, H*W) from each acting robot to each of its targets (0
    elsewhere), and ``goal_distance`` float32 (n, 1) still to travel to each goal. With
    ``candidates=k`` the candidate tokens (``candidate_features`` float32 (n, k, F),
    ``candidate_cells`` int64 (n, k), ``candidate_mask`` bool (n, k)) and with ``sectors=s`` the
    direction sectors (``sector_cells`` int64 (n, s), ``sector_mask`` bool (n, s)): the inputs of the
    shipped ``tbde_net`` and ``dme_drl`` policies (which decide in turn in the TorchRL env; here the
    team decides at once).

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

    Examples:
        >>> env = MultiRobotExplorationEnv(map_seed=1, map_size=40, n_robots=2, sensor_range_m=1.5,
        ...                                candidates=8, sectors=8)
        >>> obs, info = env.reset(seed=0)
        >>> obs["candidate_cells"].shape, obs["sector_mask"].shape, obs["acting"].shape
        ((2, 8), (2, 8), (2,))
        >>> env.observation_space.contains(obs)
        True
        >>> import numpy as np
        >>> action = [np.flatnonzero(row)[0] for row in obs["action_mask"]]
        >>> obs, reward, terminated, truncated, info = env.step(action)
        >>> env.observation_space.contains(obs)
        True
    """

    metadata = {"render_modes": []}

    def __init__(self, maps: MapSource | None = None, config: WorldConfig | None = None, *,
                 map_seed: int | None = None, map_size: int = 222, map_file: str | None = None,
                 map_resolution: float | None = None, invalid_action: str = "raise",
                 distances: bool = False, candidates: int = 0, sectors: int = 0, **world):
        if sum(x is not None for x in (maps, map_seed, map_file)) > 1:
            raise ValueError("give at most one of maps, map_seed and map_file")
        if invalid_action not in ("raise", "nearest"):
            raise ValueError(f"invalid_action must be 'raise' or 'nearest', got {invalid_action!r}")
        self.options = EnvOptions(distances, candidates, sectors)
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
        self.distances = self.options.distances
        self.core = ExplorationCore(maps, config)
        self.config = self.core.config
        n, h, w = self.core.n, self.core.h, self.core.w
        self.n_robots = n
        self.sizes = sizes = self.options.sizes(n, h, w)
        # bool Boxes, not MultiBinary: torchrl 0.15's GymEnv cannot convert a 2-D MultiBinary
        # (it calls Binary(space.n) with the shape tuple), and a bool Box matches the data's dtype.
        self.observation_space = spaces.Dict({e.name: entry_box(e, sizes, gym_shape(e, sizes))
                                              for e in entries(self.options.groups)})
        self.action_space = spaces.MultiDiscrete([h * w] * n)

    @property
    def world(self) -> ExplorationWorld | None:
        """The world of the current episode (its `metrics()` stay available after the end)."""
        return self.core.world

    def _obs(self) -> dict[str, np.ndarray]:
        o = self.options
        obs = self.core.observe(o.distances, o.candidates, sectors=o.sectors)
        return {k: v.reshape(self.observation_space[k].shape) for k, v in obs.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.core.rng = self.np_random  # one Generator: gymnasium's, seeded by reset(seed=...)
        world = self.core.reset()
        obs = self._obs()
        info = {_ACTING: obs[_ACTING].copy(), _COVERAGE: world.coverage()}
        return obs, info

    def step(self, action):
        result, replaced = self.core.step(action, self.invalid_action)
        obs = self._obs()
        world = self.core.world
        info = {
            K.REWARD_TERMS: dict(result.reward_terms), K.ELAPSED_S: result.elapsed_s,
            _DECISIONS: result.decisions, _ACTING: obs[_ACTING].copy(), _COVERAGE: world.coverage(),
            "replaced": replaced,
        }
        if world.done:
            info[K.METRICS] = world.metrics().summary()
        return obs, float(result.reward), bool(result.terminated), bool(result.truncated), info


_ACTING, _COVERAGE, _DECISIONS = K.ACTING[-1], K.METRIC_COVERAGE[-1], K.METRIC_DECISIONS[-1]


def _res(resolution: float | None) -> dict:
    return {} if resolution is None else {"resolution": resolution}


def register() -> None:
    """Register ``"tbde/MultiRobotExploration-v0"`` with Gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="tbde.envs.gym_env:MultiRobotExplorationEnv")
