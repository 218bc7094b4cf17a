"""ExplorationEnv: the TorchRL environment over ExplorationWorld.

One env step is one decision step of the world (`ExplorationWorld.step`): every acting robot
(one asking for a goal) picks a frontier target cell, then simulated time runs until some robot
asks again or the episode ends. Batch size ``()``; the agent group ``"agents"`` has batch dim
n = ``config.n_robots``. H x W is the map shape.

Keys (compact: maps uint8, masks bool; ~0.25 MB per observation at 222 x 222 with 2 robots). The
specs are generated from `tbde.envs.schema` (dtype, shape, bounds, actor or critic-only per entry):

- ("agents", "observation", "local_map"): uint8 (n, H, W), Bounded 0..200. Each robot's map in
  the paper's encoding: unknown 0, obstacle 100, free 200.
- ("agents", "observation", "cell"): int64 (n, 2). The robot's own (row, col).
- ("agents", "observation", "teammate_cell" / "teammate_goal"): int64 (n, n, 2), Bounded -1..H-1 /
  W-1. What robot i last heard of robot j's cell and goal (itself: now); -1 where never heard or
  no goal.
- ("agents", "observation", "teammate_age"): float32 (n, n), Bounded 0..1e4. Seconds since i heard
  j; AGE_CAP_S = 1e4 where never (the world says inf; specs stay finite).
- ("agents", "observation", "decision_age"): float32 (n, 1), Bounded 0..1e4. Seconds since the
  robot last chose a goal (since the start before its first): its own clock.
- ("agents", "action_mask"): bool (n, H*W). Acting robot: True exactly on its frontier target
  cells (``world.targets(i).cells``). Non-acting robot: a single True at its own cell, a
  placeholder so that a masked distribution never sees an all-False row.
- ("agents", "acting"): bool (n, 1). The robot must choose a goal now.
- ("state", "global_map") uint8 (H, W), ("state", "cells") / ("state", "goals") int64 (n, 2): the
  server's view, for centralized critics (goals -1 where none).
- With ``distances=True`` (for models that take the planner's path lengths; see
  `tbde.envs.observation.observe`): ("agents", "observation", "target_distance") float32 (n, H*W), the
  shortest-path length in cells from each acting robot to each of its targets (0 elsewhere and
  for non-acting robots), and ("state", "goal_distance") float32 (n, 1), the path each robot still
  has to travel to its goal (0: none); both Bounded 0..2 H W.
- With ``candidates=k`` / ``sectors=s``: the candidate tokens and direction sectors (`tbde.envs.schema`).
- ("agents", "action"): int64 (n,), Categorical(H*W, mask=...). A flat cell index r * W + c. The
  spec's mask is kept equal to ("agents", "action_mask") after every reset and step.
- ("agents", "reward"): float32 (n, 1). The team reward, repeated per agent.
- ("reward_terms", name): float32 (1,) for explore, repeat, time, decision, complete; "elapsed_s"
  float32 (1,), the simulated seconds of the step.
- ("metrics", name): float32 (1,) time_s, distance_m, coverage, overlap and int64 (1,) decisions:
  the running episode metrics, the final ones (`ExplorationWorld.metrics()`) at a done; overlap
  is NaN until then (it costs a pass over every robot's map).
- "done" / "terminated" / "truncated": bool (1,) at the root (the VMAS convention; collectors and
  losses expand them to the agents).

Decisions in turn (``turns=True``): when several robots ask at once, each env step is one robot's
decision (the lowest index first), the only one acting; its observation holds the goals that
teammates in contact chose earlier in the round (in "teammate_goal" and in its candidate tokens),
exactly what the coordinated baselines see. The world runs only after the last one: the steps
before it have reward 0, "elapsed_s" 0 and are never done.

Actions of non-acting agents are ignored; an acting agent's cell outside its mask raises
ValueError. The spec's mask follows the observation after every reset and step, so
``env.rand_action()`` picks valid cells. Batched copies (ParallelEnv) and collectors' default
``RandomPolicy`` clone the spec and do not see those updates: use `MaskedRandomPolicy`
(`tbde.envs.random_policy`) or
``TransformedEnv(ParallelEnv(...), ActionMask(("agents", "action"), ("agents", "action_mask")))``.

Seeding: one numpy Generator draws every episode's map (from a list: uniformly; from a factory:
its seed) and then the world seed (start cells); ``env.set_seed(s)`` reseeds it.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from tbde.envs import keys as K
from tbde.envs.core import ExplorationCore, MapSource
from tbde.envs.observation import observation_tensordict
from tbde.envs.schema import Entry, EnvOptions, Sizes, entries
from tbde.world.config import WorldConfig
from tbde.world.world import ExplorationWorld


def entry_spec(entry: Entry, sizes: Sizes, device=None) -> TensorSpec:
    """The TorchRL spec of one schema entry: bool -> Categorical(2), bounded -> Bounded, else Unbounded."""
    shape = entry.shape(sizes)
    dtype = torch.from_numpy(np.zeros(0, dtype=entry.dtype)).dtype
    if entry.dtype is np.bool_:
        return Categorical(2, shape=shape, dtype=torch.bool, device=device)
    if not entry.bounded:
        return Unbounded(shape=shape, dtype=dtype, device=device)
    low, high = entry.bounds(sizes)
    if isinstance(low, np.ndarray):
        low, high = torch.from_numpy(low), torch.from_numpy(high)
    return Bounded(low=low, high=high, shape=shape, dtype=dtype, device=device)


def composite_spec(selected, sizes: Sizes, device=None) -> Composite:
    """The Composite of the entries ``selected``; groups under "agents" have batch (n,)."""
    spec = Composite({}, device=device)
    for entry in selected:
        for depth in range(1, len(entry.key)):
            group = entry.key[:depth]
            if group not in spec.keys(include_nested=True):
                spec[group] = Composite({}, shape=(sizes.n,) if entry.per_agent else (), device=device)
        spec[entry.key] = entry_spec(entry, sizes, device)
    return spec


class ExplorationEnv(EnvBase):
    """Multi-robot frontier exploration as a TorchRL env (see the module docstring for keys).

    `maps`: a GridMap, a list of GridMaps of one shape (each reset picks one uniformly at random
    with the env's Generator), or a callable ``seed -> GridMap`` (called once with seed 0 to learn
    the shape, then with a drawn seed at every reset). `config`: WorldConfig (default: its
    defaults). `seed`: seeds the Generator (None: fresh entropy). `distances`: also emit the
    planner's path lengths ("target_distance", "goal_distance"). `candidates=k`: also each acting
    robot's k nearest frontier targets as tokens ("candidate_features", "candidate_cells",
    "candidate_mask"; `tbde.world.candidate_tokens`), for the candidate policy. `sectors=s`: also each
    acting robot's nearest target per direction sector ("sector_cells", "sector_mask";
    `tbde.world.sectors`), for DME-DRL. `turns`: decisions in turn (module docstring). These four
    are an `EnvOptions` (``env.options``): what a model declares it needs
    (`tbde.networks.factory.env_options`); ``ExplorationEnv(maps, **asdict(options))`` builds its env.

    ``env.world`` is the current episode's ExplorationWorld; ``env.world.metrics()`` stays
    available after a done until the next reset.

    Examples:
        >>> from tbde.envs.keys import ACTING, LOCAL_MAP
        >>> from tbde.world import WorldConfig, random_map
        >>> env = ExplorationEnv(random_map(1, size=40), WorldConfig(n_robots=2, sensor_range_m=1.5),
        ...                      seed=0, candidates=8)
        >>> td = env.reset()
        >>> td[LOCAL_MAP].shape, td[LOCAL_MAP].dtype
        (torch.Size([2, 40, 40]), torch.uint8)
        >>> bool(td[ACTING].any())
        True
        >>> env.observation_spec.is_in(td.select(*env.observation_spec.keys(True, True)))
        True
        >>> from tbde.envs.random_policy import MaskedRandomPolicy
        >>> td = env.step(MaskedRandomPolicy(seed=0)(td))
        >>> env.observation_spec.is_in(td["next"].select(*env.observation_spec.keys(True, True)))
        True
    """

    def __init__(self, maps: MapSource, config: WorldConfig | None = None, seed: int | None = None,
                 device="cpu", distances: bool = False, candidates: int = 0, turns: bool = False,
                 sectors: int = 0):
        super().__init__(device=device, batch_size=torch.Size([]))
        self.options = options = EnvOptions(distances, candidates, sectors, turns)
        self.distances, self.candidates = options.distances, options.candidates
        self.sectors, self.turns = options.sectors, options.turns
        self._round: dict[int, int] = {}  # turns: goals chosen so far in this decision round
        self._queue: list[int] = []  # turns: the asking robots still to decide, in order
        self.core = ExplorationCore(maps, config, seed)
        self.config = self.core.config
        self.n_agents = n = self.core.n
        h, w = self.core.h, self.core.w
        self.map_shape = (h, w)
        self.sizes = sizes = options.sizes(n, h, w)
        dev = self.device
        self._metrics = entries(("metrics",))
        self.full_observation_spec = composite_spec(entries(options.groups + ("metrics", "step")), sizes, dev)
        action = Categorical(h * w, shape=(n,), dtype=torch.int64, device=dev)
        self.full_action_spec = Composite(
            {K.AGENTS: Composite({K.ACTION[-1]: action}, shape=(n,), device=dev)}, device=dev,
        )
        self.full_reward_spec = Composite(
            {K.AGENTS: Composite({K.REWARD[-1]: Unbounded(shape=(n, 1), dtype=torch.float32, device=dev)},
                                 shape=(n,), device=dev)},
            device=dev,
        )
        self.full_done_spec = Composite(
            {key: Categorical(2, shape=(1,), dtype=torch.bool, device=dev)
             for key in (K.DONE, K.TERMINATED, K.TRUNCATED)},
            device=dev,
        )

    # ------------------------------------------------------------------ API
    @property
    def world(self) -> ExplorationWorld | None:
        """The current episode's world (None before the first reset)."""
        return self.core.world

    def _set_seed(self, seed: int | None) -> None:
        self.core.seed(seed)

    def _start_round(self) -> None:
        world = self.core.world
        self._round = {}
        self._queue = [] if world.done else list(world.asking)

    def _observation(self) -> TensorDict:
        if self.turns:
            arrays = self.core.observe(self.distances, self.candidates, fresh=self._round,
                                       acting_robots=self._queue[:1], sectors=self.sectors)
        else:
            arrays = self.core.observe(self.distances, self.candidates, sectors=self.sectors)
        td = observation_tensordict(arrays)
        self.full_action_spec[K.ACTION].update_mask(td.get(K.ACTION_MASK))
        _, metrics = self.core.metrics()
        dtype = {e.key: self.full_observation_spec[e.key].dtype for e in self._metrics}
        td[K.METRICS] = TensorDict({e.name: torch.tensor([metrics[e.name]], dtype=dtype[e.key])
                                    for e in self._metrics})
        return td

    def _quiet(self, td: TensorDict) -> TensorDictBase:
        """``td`` with the step entries of a step in which the world did not move (reset, a turn)."""
        td[K.REWARD_TERMS] = TensorDict({k: torch.zeros(1) for k in K.REWARD_TERM_NAMES})
        td[K.ELAPSED_S] = torch.zeros(1)
        false = torch.zeros(1, dtype=torch.bool)
        td.update({K.DONE: false, K.TERMINATED: false.clone(), K.TRUNCATED: false.clone()})
        return td.to(self.device) if self.device != torch.device("cpu") else td

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.core.reset()
        self._start_round()
        return self._quiet(self._observation())

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(K.ACTION).detach().to("cpu").numpy()
        if not self.turns:
            result, _ = self.core.step(action)
        else:
            if not self._queue:
                raise RuntimeError("the episode is over; call reset()")
            goals, _ = self.core.goals(action, robots=self._queue[:1])
            self._round.update(goals)
            self._queue.pop(0)
            if self._queue:  # the next robot's turn: the world has not moved
                return self._turn_step()
            result = self.core.world.step(self._round)
            self._start_round()
        td = self._observation()
        n = self.n_agents
        td[K.REWARD] = torch.full((n, 1), result.reward, dtype=torch.float32)
        td[K.REWARD_TERMS] = TensorDict(
            {k: torch.tensor([result.reward_terms[k]], dtype=torch.float32) for k in K.REWARD_TERM_NAMES}
        )
        td[K.ELAPSED_S] = torch.tensor([result.elapsed_s], dtype=torch.float32)
        terminated, truncated = bool(result.terminated), bool(result.truncated)
        td.update({
            K.DONE: torch.tensor([terminated or truncated]),
            K.TERMINATED: torch.tensor([terminated]),
            K.TRUNCATED: torch.tensor([truncated]),
        })
        return td.to(self.device) if self.device != torch.device("cpu") else td

    def _turn_step(self) -> TensorDictBase:
        td = self._observation()
        td[K.REWARD] = torch.zeros((self.n_agents, 1), dtype=torch.float32)
        return self._quiet(td)


__all__ = ["ExplorationEnv", "composite_spec", "entry_spec"]
