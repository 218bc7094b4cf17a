"""PettingZoo ParallelEnv over ExplorationWorld (a thin layer over `tbde.envs.core`; no torch).

Each robot is an agent that sees only what it knows (decentralized execution); `state()` is the
server's view for centralized critics. It serves MARL code written for PettingZoo, and TorchRL
through ``torchrl.envs.PettingZooWrapper``::

    env = MultiRobotExplorationParallelEnv(map_seed=3, n_robots=2, comm_range_m=5.0)
    obs, infos = env.reset(seed=0)
    actions = {a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents}
    obs, rewards, terminations, truncations, infos = env.step(actions)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from tbde.envs.core import MapSource
from tbde.envs.gym_env import MultiRobotExplorationEnv, entry_box
from tbde.envs.keys import (
    ACTING,
    ACTION_MASK,
    ELAPSED_S,
    METRIC_FLOAT_NAMES,
    METRIC_INT_NAMES,
    REWARD_TERM_NAMES,
)
from tbde.envs.schema import entries
from tbde.world.config import WorldConfig
from tbde.world.world import ExplorationWorld


class MultiRobotExplorationParallelEnv(ParallelEnv):
    """PettingZoo ParallelEnv: agents "robot_0".."robot_{n-1}"; one step = one decision step of the team.

    Observation of each agent (a Dict; map H x W, n robots), only what that robot knows:
    ``local_map`` uint8 (H, W) its own map; ``cell`` int64 (2,) its cell; ``teammate_cell`` /
    ``teammate_goal`` int64 (n, 2) what it last heard of each robot (-1: never / no goal);
    ``teammate_age`` float32 (n,) seconds since (capped at AGE_CAP_S); ``action_mask`` int8
    (H*W,) 1 on its frontier targets when acting, else a single 1 at its own cell (a placeholder;
    int8 because gymnasium's ``Discrete.sample(mask=...)`` requires it); ``acting`` bool (1,);
    ``decision_age`` float32 (1,); with ``distances=True`` also ``target_distance`` float32 (H*W,),
    with ``candidates=k`` / ``sectors=s`` its candidate tokens / direction sectors. These are robot
    i's rows of the actor entries of `tbde.envs.schema` (generated from it). ``state()`` (Dict,
    ``state_space``): the server's ``global_map`` uint8 (H, W), ``cells`` / ``goals`` int64 (n, 2),
    with ``distances=True`` also ``goal_distance`` float32 (n, 1): the schema's critic-only state.

    Action of each agent: Discrete(H*W), a flat cell index. Only acting agents' actions count:
    an acting agent's action is required, and a cell outside its mask raises a ValueError naming
    the agent (``invalid_action="raise"``) or is replaced by its nearest target (``"nearest"``,
    info ``replaced``). Others' actions may be absent and are ignored.

    Every agent gets the team reward and the world's terminated / truncated; at the end
    ``agents`` becomes []. Infos: per agent, the same numeric keys on every reset and step (so
    TorchRL's wrapper can stack them): ``acting``, ``replaced``, ``elapsed_s``, ``reward_<term>``
    for the terms of `StepResult.reward_terms`, and the episode metrics so far ``time_s``,
    ``distance_m``, ``coverage``, ``overlap``, ``decisions`` (the final ones on the last step;
    the full `EpisodeMetrics` stay in ``env.world.metrics()``).

    Constructor: as `tbde.envs.gym_env.MultiRobotExplorationEnv` (map source, ``config`` and
    WorldConfig fields as keywords), which parses it. ``reset(seed=...)`` reseeds the Generator
    that draws the maps and starts: the same seed and actions give the same episode.

    Examples:
        >>> env = MultiRobotExplorationParallelEnv(map_seed=3, map_size=40, n_robots=2, sensor_range_m=1.5,
        ...                                        comm_range_m=5.0, candidates=8)
        >>> obs, infos = env.reset(seed=0)
        >>> sorted(obs) == env.possible_agents == ["robot_0", "robot_1"]
        True
        >>> obs["robot_0"]["candidate_cells"].shape, obs["robot_0"]["local_map"].shape
        ((8,), (40, 40))
        >>> all(env.observation_space(a).contains(obs[a]) for a in env.agents)
        True
        >>> "global_map" in obs["robot_0"], env.state_space.contains(env.state())
        (False, True)
        >>> actions = {a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents}
        >>> obs, rewards, terminations, truncations, infos = env.step(actions)
        >>> all(env.observation_space(a).contains(obs[a]) for a in env.agents)
        True
    """

    metadata = {"name": "tbde_multi_robot_exploration_v0", "render_modes": []}

    def __init__(self, maps: MapSource | None = None, config: WorldConfig | None = None, *,
                 map_seed: int | None = None, map_size: int = 222, map_file: str | None = None,
                 map_resolution: float | None = None, invalid_action: str = "raise",
                 distances: bool = False, candidates: int = 0, sectors: int = 0, **world):
        known = {f.name for f in dataclasses.fields(WorldConfig)}
        for key in world:
            if key not in known:
                raise TypeError(f"{type(self).__name__}() got an unexpected keyword argument {key!r}; world "
                                f"settings are the WorldConfig fields {sorted(known)}")
        # The Gymnasium env checks the arguments, builds the core and the (joint) spaces once.
        gym = MultiRobotExplorationEnv(maps, config, map_seed=map_seed, map_size=map_size, map_file=map_file,
                                       map_resolution=map_resolution, invalid_action=invalid_action,
                                       distances=distances, candidates=candidates, sectors=sectors, **world)
        self.core, self.config, self.options = gym.core, gym.config, gym.options
        self.invalid_action, self.distances = gym.invalid_action, gym.distances
        self.render_mode = None
        n, h, w, sizes = self.core.n, self.core.h, self.core.w, gym.sizes
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[str] = []
        groups = self.options.groups
        own = entries(groups, readers=("actor",), per_agent=True)  # robot i's rows of what robots know

        def agent_space() -> spaces.Dict:  # the same for every robot (each seeded apart)
            # the mask as int8: gymnasium's Discrete.sample(mask=...) requires it
            return spaces.Dict({e.name: entry_box(e, sizes, e.shape(sizes)[1:],
                                                  np.int8 if e.name == _MASK else None) for e in own})

        self.observation_spaces = {a: agent_space() for a in self.possible_agents}
        self.action_spaces = {a: spaces.Discrete(h * w) for a in self.possible_agents}
        self.state_space = spaces.Dict({e.name: entry_box(e, sizes)
                                        for e in entries(groups, readers=("critic",), per_agent=False)})
        self._own = tuple(e.name for e in own)
        self._arrays: dict[str, np.ndarray] | None = None

    # ---------------------------------------------------------------- spaces (cached, per agent)
    def observation_space(self, agent: str) -> spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    @property
    def world(self) -> ExplorationWorld | None:
        """The world of the current episode (its `metrics()` stay available after the end)."""
        return self.core.world

    # ---------------------------------------------------------------- episodes
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode (``options`` is accepted and ignored); returns (observations, infos)."""
        if seed is not None:
            self.core.seed(seed)
        self.core.reset()
        self.agents = list(self.possible_agents)
        self._arrays = self._observe()
        return self._observations(), self._infos()

    def step(self, actions: Mapping):
        world = self.core.world
        if world is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode is over (agents is empty); call reset()")
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict agent -> cell index, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.observation_spaces]
        if unknown:
            raise ValueError(f"actions for unknown agents {unknown}; the agents are {self.possible_agents}")
        names = self.possible_agents
        missing = [names[i] for i in world.asking if names[i] not in actions]
        if missing:
            raise ValueError(f"acting agents {missing} got no action; every acting agent (acting True in its "
                             "observation) must choose a cell of its action_mask")
        flat = np.zeros(self.core.n)
        for i in world.asking:
            value = np.asarray(actions[names[i]])
            if value.size != 1 or not np.issubdtype(value.dtype, np.number):
                raise ValueError(f"{names[i]}: the action must be one flat cell index, "
                                 f"got {actions[names[i]]!r}")
            flat[i] = value.reshape(())
        try:
            goals, replaced = self.core.goals(flat, self.invalid_action)
        except ValueError as err:  # the core numbers robots; name the agent
            mask = self._arrays[_MASK]
            bad = [names[i] for i in world.asking
                   if not (flat[i].is_integer() and 0 <= flat[i] < mask.shape[1] and mask[i, int(flat[i])])]
            raise ValueError(f"{bad[0]}: {err}" if bad else str(err)) from None
        result = world.step(goals)
        self._arrays = self._observe()
        live = self.agents
        observations = self._observations()
        rewards = {a: float(result.reward) for a in live}
        terminations = {a: bool(result.terminated) for a in live}
        truncations = {a: bool(result.truncated) for a in live}
        infos = self._infos(result, replaced)
        if world.done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> dict[str, np.ndarray]:
        """The server's view (see `state_space`): for centralized critics only, never a policy input."""
        if self._arrays is None:
            raise RuntimeError("call reset() before state()")
        return {k: self._arrays[k].copy() for k in self.state_space.keys()}

    # ---------------------------------------------------------------- helpers
    def _observe(self) -> dict[str, np.ndarray]:
        o = self.options
        return self.core.observe(o.distances, o.candidates, sectors=o.sectors)

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        a = self._arrays
        return {name: {k: a[k][i].astype(np.int8) if k == _MASK else a[k][i] for k in self._own}
                for i, name in enumerate(self.possible_agents)}

    def _infos(self, result=None, replaced=()) -> dict[str, dict]:
        # The full metrics every step, overlap included (~0.1 ms at 222 x 222, under 1 % of a step): no
        # NaN, so infos compare equal across seeded runs (pettingzoo.test.parallel_seed_test).
        metrics = self.core.world.metrics()
        terms = result.reward_terms if result is not None else {}
        team = {ELAPSED_S: float(result.elapsed_s) if result is not None else 0.0,
                **{f"reward_{k}": float(terms.get(k, 0.0)) for k in REWARD_TERM_NAMES},
                **{k: float(getattr(metrics, k)) for k in METRIC_FLOAT_NAMES},
                **{k: int(getattr(metrics, k)) for k in METRIC_INT_NAMES}}
        acting = self._arrays[_ACTING][:, 0]
        return {name: {_ACTING: bool(acting[i]), "replaced": i in replaced, **team}
                for i, name in enumerate(self.possible_agents)}


_MASK, _ACTING = ACTION_MASK[-1], ACTING[-1]
