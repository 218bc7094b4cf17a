"""The numpy core shared by the TorchRL and Gymnasium environments (no torch, no gymnasium).

`ExplorationCore` holds the map source (one map, a list, or a seeded factory), a cache of
worlds, the seeded numpy Generator that picks each episode's map and start, the observation
arrays, and the check of the robots' actions. `tbde.envs.torchrl_env.ExplorationEnv`
(TorchRL) and `tbde.envs.gym_env.MultiRobotExplorationEnv` (Gymnasium) are thin layers over it.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Sequence

import numpy as np

from tbde.envs.keys import METRIC_FLOAT_NAMES, METRIC_INT_NAMES, METRIC_OVERLAP
from tbde.envs.observation import observe
from tbde.world.candidate_tokens import CandidateBuilder
from tbde.world.cells import FREE
from tbde.world.config import WorldConfig
from tbde.world.maps import GridMap
from tbde.world.world import EpisodeMetrics, ExplorationWorld, StepResult

#: A reset whose episode is already over (nothing to explore from the start) draws again.
MAX_RESET_TRIES = 8
#: Worlds kept per env, keyed by map object (a world costs ~1.5 MB at 222 x 222, 2 robots).
WORLD_CACHE_SIZE = 16

MapSource = GridMap | Sequence[GridMap] | Callable[[int], GridMap]


class ExplorationCore:
    """Maps, worlds, seeding, observations and action checks shared by the TorchRL and Gym envs.

    `maps`: a GridMap; a non-empty list of GridMaps of one shape (each reset picks one uniformly
    with `rng`); or a callable ``seed -> GridMap`` (each reset calls it with a seed drawn from
    `rng`). A callable is called once here with seed 0 to learn the map shape; every map it makes
    later must have that shape. Each reset draws the map, then the world seed (start cells).
    """

    def __init__(self, maps: MapSource, config: WorldConfig | None = None, seed: int | None = None,
                 world_cache: int = WORLD_CACHE_SIZE):
        config = WorldConfig() if config is None else config
        if not isinstance(config, WorldConfig):
            raise TypeError(f"config must be a WorldConfig or None, got {type(config).__name__}")
        self.config = config
        self.n = config.n_robots
        self._list: list[GridMap] | None = None
        self._factory: Callable[[int], GridMap] | None = None
        if isinstance(maps, GridMap):
            self._list = [maps]
        elif isinstance(maps, (list, tuple)):
            self._list = _check_map_list(maps)
        elif callable(maps):
            self._factory = maps
            probe = maps(0)
            if not isinstance(probe, GridMap):
                raise TypeError(f"the map factory must return a GridMap, got {type(probe).__name__} "
                                "for seed 0")
            self._probe = probe
        else:
            raise TypeError("maps must be a GridMap, a list of GridMaps or a callable seed -> GridMap, "
                            f"got {type(maps).__name__}")
        self.shape = self._list[0].shape if self._list is not None else self._probe.shape
        self.h, self.w = self.shape
        self.rng = np.random.default_rng(seed)
        self._cache: OrderedDict[int, tuple[GridMap, ExplorationWorld]] = OrderedDict()
        self._cache_size = max(1, int(world_cache))
        self.world: ExplorationWorld | None = None
        self._builder: CandidateBuilder | None = None  # candidate tokens' planner buffers

    # ------------------------------------------------------------- episodes
    def seed(self, seed: int | None) -> None:
        """Reseed the Generator that draws every episode's map and start cells."""
        self.rng = np.random.default_rng(seed)

    def _next_grid(self) -> GridMap:
        if self._list is not None:
            return self._list[int(self.rng.integers(len(self._list)))]
        s = int(self.rng.integers(2**31 - 1))
        grid = self._factory(s)
        if not isinstance(grid, GridMap):
            raise TypeError(f"the map factory must return a GridMap, got {type(grid).__name__} for seed {s}")
        if grid.shape != self.shape:
            raise ValueError(f"the map factory returned a map of shape {grid.shape} for seed {s}; the env "
                             f"was built for shape {self.shape} (the shape of maps(0)) and all maps must "
                             "share it")
        return grid

    def _world_for(self, grid: GridMap) -> ExplorationWorld:
        key = id(grid)  # the cache holds the grid, so its id is not reused while cached
        hit = self._cache.get(key)
        if hit is not None and hit[0] is grid:
            self._cache.move_to_end(key)
            return hit[1]
        world = ExplorationWorld(grid, self.config)
        self._cache[key] = (grid, world)
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return world

    def reset(self) -> ExplorationWorld:
        """Start an episode on the next map, from random start cells; returns its world."""
        for _ in range(MAX_RESET_TRIES):
            world = self._world_for(self._next_grid())
            world.reset(seed=int(self.rng.integers(2**63 - 1)))
            if not world.done:
                self.world = world
                return world
        raise RuntimeError(f"{MAX_RESET_TRIES} resets in a row gave episodes that were over at the start "
                           "(nothing to explore); check the maps and sensor_range_m")

    def _world(self) -> ExplorationWorld:
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        return self.world

    # --------------------------------------------------------- observations
    def observe(self, distances: bool = False, candidates: int = 0, fresh: dict[int, int] | None = None,
                acting_robots=None, sectors: int = 0) -> dict[str, np.ndarray]:
        """Fresh numpy arrays of the current state (nothing aliases the world); see `observe`."""
        if candidates and self._builder is None:
            self._builder = CandidateBuilder()
        return observe(self._world(), distances, candidates, self._builder, fresh=fresh,
                       acting_robots=acting_robots, sectors=sectors)

    def metrics(self) -> tuple[EpisodeMetrics | None, dict[str, float]]:
        """Running scalar metrics; the full EpisodeMetrics (and overlap) once the episode is over."""
        world = self._world()
        if world.done:
            m = world.metrics()
            return m, {k: getattr(m, k) for k in METRIC_FLOAT_NAMES + METRIC_INT_NAMES}
        return None, {**world.running_metrics(), METRIC_OVERLAP[-1]: math.nan}  # overlap costs n map passes

    # --------------------------------------------------------------- actions
    def goals(self, action, invalid: str = "raise", robots=None) -> tuple[dict[int, int], list[int]]:
        """The world's goals from one flat cell index per robot; only acting robots count
        (``robots``: those of them that decide now, default every asking robot).

        An acting robot's cell must be one of its frontier targets: ``invalid="raise"`` raises a
        ValueError naming the robot and the cell; ``"nearest"`` replaces it by the target nearest
        to it (Euclidean, ties to the lowest index). Returns the goals and the replaced robots.
        """
        world = self._world()
        a = np.asarray(action).reshape(-1)
        if a.size != self.n:
            raise ValueError(f"expected one action per robot ({self.n}), got {a.size} "
                             f"(shape {np.shape(action)})")
        goals, replaced = {}, []
        size = self.h * self.w
        for i in world.asking if robots is None else robots:
            cells = world.targets(i).cells
            value = a[i]
            ok = float(value).is_integer() and 0 <= value < size
            if ok and np.any(cells == int(value)):
                goals[i] = int(value)
                continue
            if invalid == "nearest":
                flat = int(np.clip(np.rint(value), 0, size - 1)) if math.isfinite(float(value)) else 0
                r, c = divmod(flat, self.w)
                d2 = (cells // self.w - r) ** 2 + (cells % self.w - c) ** 2
                goals[i] = int(cells[int(np.argmin(d2))])
                replaced.append(i)
                continue
            where = f"cell {int(value)} = (row, col) {divmod(int(value), self.w)}" if ok else f"{value!r}"
            kind = ("not a cell index" if not ok else
                    "not free in its map" if world.local_map(i).flat[int(value)] != FREE else
                    "not one of its frontier targets")
            raise ValueError(f"agent {i} is acting and chose {where}, which is {kind}; it must choose one of "
                             f"its {cells.size} frontier target cells (True in its action_mask)")
        return goals, replaced

    def step(self, action, invalid: str = "raise") -> tuple[StepResult, list[int]]:
        goals, replaced = self.goals(action, invalid)
        return self._world().step(goals), replaced


def _check_map_list(maps) -> list[GridMap]:
    maps = list(maps)
    if not maps:
        raise ValueError("maps must not be empty")
    for k, m in enumerate(maps):
        if not isinstance(m, GridMap):
            raise TypeError(f"maps[{k}] must be a GridMap, got {type(m).__name__}")
    shape = maps[0].shape
    odd = [(k, m.name, m.shape) for k, m in enumerate(maps) if m.shape != shape]
    if odd:
        shown = ", ".join(f"maps[{k}] {name!r} {s}" for k, name, s in odd[:5])
        more = f" and {len(odd) - 5} more" if len(odd) > 5 else ""
        raise ValueError(f"all maps must have the same shape (the specs depend on it): maps[0] "
                         f"{maps[0].name!r} is {shape}, but {shown}{more}")
    return maps
