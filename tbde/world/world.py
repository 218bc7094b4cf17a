"""ExplorationWorld: a robot team exploring a ground-truth map (paper sections 3, 4.2, 4.3).

Event-driven: `step(goals)` gives each robot that asked for one a goal, then advances
simulated time in ticks of dt until some robot needs a new goal or the episode ends. Knows
nothing of torch or of any policy; the hot loop is `dynamics.advance` (numba).
"""

from __future__ import annotations

import copy
import math
import time

import cv2
import numpy as np

from tbde.world import dynamics as dyn
from tbde.world import starts as placement
from tbde.world.blocking import TeamBlocking
from tbde.world.budget import check_world_memory
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.config import WorldConfig, check_sensing
from tbde.world.coverage import CoverageSpaces
from tbde.world.frontiers import FrontierTargets, frontier_cells_near, goal_is_live
from tbde.world.incremental import WorldIndex
from tbde.world.lidar import flat_rays
from tbde.world.maps import GridMap
from tbde.world.queries import WorldQueries
from tbde.world.reward import reward_terms
from tbde.world.shortest_paths import (
    Planner,
    disk_kernel,
    disk_offsets,
    traversable_mask,
)
from tbde.world.types import EpisodeMetrics, GoalError, PlacementError, RobotView, StepResult

__all__ = ["EpisodeMetrics", "ExplorationWorld", "GoalError", "PlacementError", "RobotView", "StepResult"]


class ExplorationWorld(WorldQueries, TeamBlocking):
    """The ground truth, every robot's local map and the server's global map, in one simulation.

    This file holds the simulation (reset, step, events, termination, reward); the read side (what
    each robot knows, the metrics) is `tbde.world.queries.WorldQueries`, blocked robots (by obstacles,
    and with robots_block by teammates) `tbde.world.blocking.TeamBlocking`.

    Examples:
        Two robots with a 3 m LiDAR, each sent to its nearest frontier target, explore a 4.8 m map:
        >>> from tbde.world import ExplorationWorld, WorldConfig, random_map
        >>> config = WorldConfig(n_robots=2, sensor_range_m=3.0)
        >>> world = ExplorationWorld(random_map(3, size=48), config, seed=0)
        >>> _ = world.reset()  # returns the robots that need a goal now (world.asking)
        >>> while not world.done:
        ...     _ = world.step({r: world.targets(r).cells[world.targets(r).nearest()] for r in world.asking})
        >>> world.metrics().outcome, world.metrics().coverage >= 0.99
        ('completed', True)
    """

    _reference = False  # tests: compute frontiers and reachability from scratch (tbde/world/incremental.py)

    def __init__(self, grid: GridMap, config: WorldConfig | None = None, seed: int | None = None,
                 starts=None):
        self.grid = grid
        if not isinstance(config or WorldConfig(), WorldConfig):
            raise TypeError(f"config must be a WorldConfig, got {type(config).__name__}")
        res = grid.resolution
        self.config = config = (config or WorldConfig()).for_map(res)  # dt_s=None: the map's tick
        self.n = config.n_robots
        self.h, self.w = grid.shape
        self._truth = np.ascontiguousarray(grid.occupied, dtype=np.uint8)
        self._rays = flat_rays(config.sensor_range_m / res, self.w)
        radius = config.robot_radius_m / res
        self._clearance = disk_offsets(radius)
        self._clearance_kernel = disk_kernel(radius)
        self._comm2 = (config.comm_range_m / res) ** 2 if math.isfinite(config.comm_range_m) else math.inf
        self._step_cells = config.speed_mps * config.dt_s / res
        check_sensing(config, res)
        self.max_time_s = config.time_cap_s(self.h * self.w * res * res)
        self._max_ticks = max(1, int(math.floor(self.max_time_s / config.dt_s + 1e-9)))
        check_world_memory(grid.shape, self.n, ticks=self._max_ticks)
        self._planner = Planner(grid.shape)
        self._index = WorldIndex(grid.shape, self.n, config.frontier_pipeline, radius, self._planner)
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._label_ground_truth()
        self._fixed_starts = None if starts is None else self._check_starts(starts)
        # Where robots may start, and the free space that counts for coverage.
        self._start_cells = self._start_region()
        self._reset_state()
        self._started = False
        # Wall seconds per part for bench/sim_speed.py: tick loop (motion, scans), frontiers, planning.
        self.timings = {"ticks": 0.0, "frontiers": 0.0, "planning": 0.0}
        self._planner.timings = self.timings

    # ------------------------------------------------------------------ setup
    def _label_ground_truth(self) -> None:
        """Fixed per map: where a robot fits and its regions (4-connected, as the planner moves:
        no squeezing diagonally), and the regions of the free space (for coverage)."""
        known = np.where(self._truth != 0, OBSTACLE, FREE).astype(np.uint8)
        self._truth_trav = traversable_mask(known, self._clearance_kernel)
        self._n_trav_labels, self._trav_labels = cv2.connectedComponents(self._truth_trav, connectivity=4)
        _, self._free_labels = cv2.connectedComponents((self._truth == 0).view(np.uint8), connectivity=4)
        self._coverage = CoverageSpaces(self._truth, self._free_labels, self._trav_labels, self._rays)

    def _start_region(self) -> np.ndarray:
        return placement.start_region(self._n_trav_labels, self._trav_labels, self.n, self.grid,
                                   self.config)

    def _draw_starts(self) -> np.ndarray:
        return placement.draw_starts(self._rng, self._start_cells, self.n, self.w, self.config,
                                  self.grid)

    def _check_starts(self, cells) -> np.ndarray:
        return placement.check_starts(cells, self.n, self._truth, self._truth_trav, self._trav_labels,
                                   self.config, self.grid.resolution)

    def _reset_state(self) -> None:
        n, h, w = self.n, self.h, self.w
        self._maps = np.zeros((n, h, w), dtype=np.uint8)
        self._dead = np.zeros((n, h, w), dtype=np.uint8)
        self._own = np.zeros((n, h, w), dtype=np.uint8)
        self._global = np.zeros((h, w), dtype=np.uint8)
        self._global_dead = np.zeros((h, w), dtype=np.uint8)
        self._stamp = np.zeros((h, w), dtype=np.int32)
        self._path = np.zeros((n, h * w), dtype=np.int64)
        self._path_len = np.ones(n, dtype=np.int64)
        self._path_idx = np.zeros(n, dtype=np.int64)
        self._seg_prog = np.zeros(n, dtype=np.float64)
        self._goal = np.full(n, -1, dtype=np.int64)
        self._decided_tick = np.zeros(n, dtype=np.int64)  # when each robot last chose a goal (0: start)
        self._goal_cluster: list[np.ndarray | None] = [None] * n
        self._status = np.full(n, dyn.IDLE, dtype=np.int64)
        self._reason = np.full(n, dyn.START, dtype=np.int64)
        self._distance = np.zeros(n, dtype=np.float64)
        self._net = 1 << np.arange(n, dtype=np.int64)
        self._heard_cell = np.full((n, n), -1, dtype=np.int64)
        self._heard_goal = np.full((n, n), -1, dtype=np.int64)
        self._heard_tick = np.full((n, n), -1, dtype=np.int64)
        self._visible = np.zeros(len(self._rays.nodes), dtype=np.uint8)
        self._index.reset(self._maps, self._dead, self._global, self._global_dead, self._reference)
        self._last_scan = np.full((n, 2), -1, dtype=np.int64)  # (cell, step id) of the last scan
        self._seen = np.zeros(len(self._rays.cells), dtype=np.uint8)
        self._queue = np.zeros(self.config.min_frontier_size + 1, dtype=np.int64)
        self._progress = np.zeros(self._max_ticks + 1, dtype=np.int64)
        self._trail = np.zeros((n, self._max_ticks + 1), dtype=np.int64)
        self._counters = np.zeros(4, dtype=np.int64)
        self._tick = 0
        self._step_id = 0
        self._witness = -1
        self._witness_until = -1
        self._decisions = 0
        self._terminated = False
        self._exhausted = False  # ended with nothing reachable left to see, the completion rule unmet
        self._truncated = False
        # Frontier clusters smaller than this are ignored until none of the others is left;
        # then every cluster counts (a short LiDAR leaves only small ones), see _check_done.
        self._min_size = self.config.min_frontier_size
        self._asking: list[int] = []
        self._targets: dict[int, FrontierTargets] = {}
        self._reset_blocking()

    def reset(self, seed: int | None = None, starts=None) -> list[int]:
        """Start a new episode; returns the robots asking for a goal."""
        if seed is not None:
            self._seed = seed
            self._rng = np.random.default_rng(seed)
        self._reset_state()
        if starts is not None:
            cells = self._check_starts(starts)
        elif self._fixed_starts is not None:
            cells = self._fixed_starts
        else:
            cells = self._draw_starts()
        self._start = cells.astype(np.int64)
        self._path[:, 0] = self._start
        # Coverage counts the free space the team can reach or see (tbde/world/coverage.py).
        self._set_coverage_space(self._coverage.of_starts(self._start))
        self._started = True
        self._advance(first=True)
        if self._covered():
            self._finish()  # the start's scans already meet the completion rule
        else:
            self._collect_requests()
            if not self._asking and not self._check_done():
                self._run()  # nobody has a target yet: let time pass until that changes
        self._counters[:3] = 0  # the start's scan is not rewarded
        return list(self._asking)

    def clone(self) -> ExplorationWorld:
        """An independent copy of the world as it is now, mid-episode (what-if rollouts)."""
        twin = copy.deepcopy(self)
        twin._index.relink(twin._maps, twin._dead, twin._global, twin._global_dead)
        return twin

    # ------------------------------------------------------------------ step
    def step(self, goals) -> StepResult:
        """Give goals to the asking robots, then run until one needs a goal or the episode ends.

        `goals`: {robot: (row, col) or flat cell index} or a sequence aligned with `asking`.
        Every asking robot must get a goal: a known free cell in its own map that it can reach
        (normally one of `targets(robot).cells`).
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self.done:
            raise RuntimeError("the episode is over; call reset()")
        goals = self._normalise_goals(goals)
        self._step_id += 1
        self._counters[:3] = 0
        start_tick = self._tick
        for robot, cell in goals.items():
            self._assign(robot, cell)
        self._asking = []
        self._targets.clear()
        self._run()
        return self._reward(start_tick, len(goals))

    def _normalise_goals(self, goals) -> dict[int, int]:
        if not isinstance(goals, dict):
            goals = list(goals)
            if len(goals) != len(self._asking):
                raise GoalError(f"expected {len(self._asking)} goals for robots {self._asking}, "
                                f"got {len(goals)}")
            goals = dict(zip(self._asking, goals, strict=True))
        missing = [r for r in self._asking if r not in goals]
        extra = [r for r in goals if r not in self._asking]
        if missing or extra:
            raise GoalError(f"goals must be given for exactly the asking robots {self._asking}; "
                            f"missing {missing}, not asking {extra}")
        out = {}
        size = self.h * self.w
        for robot, cell in goals.items():
            if np.ndim(cell) == 0:
                flat = int(cell)
                if not 0 <= flat < size:
                    raise GoalError(f"goal for robot {robot} must be a cell index in [0, {size}), got {flat}")
            else:
                r, c = (int(v) for v in cell)
                if not (0 <= r < self.h and 0 <= c < self.w):
                    raise GoalError(f"goal for robot {robot} ({r}, {c}) is outside the {self.h}x{self.w} map")
                flat = r * self.w + c
            value = self._maps[robot].flat[flat]
            if value != FREE:
                kind = {UNKNOWN: "unknown", OBSTACLE: "an obstacle"}[int(value)]
                raise GoalError(f"goal for robot {robot} at {divmod(flat, self.w)} is {kind} in its map; "
                                "a goal must be a known free cell")
            if not self._targets[robot].paths.can_reach(flat):
                raise GoalError(f"goal for robot {robot} at {divmod(flat, self.w)} is not reachable from it")
            out[robot] = flat
        return out

    def _assign(self, robot: int, cell: int) -> None:
        targets = self._targets[robot]
        if self.config.frontier_pipeline == "paper":  # its goals are re-checked cluster by cluster
            hit = np.flatnonzero(targets.cells == cell)
            self._goal_cluster[robot] = targets.cluster_cells(int(hit[0])) if hit.size else None
        self._set_path(robot, self._path_to(robot, targets.paths, cell))
        self._goal[robot] = cell
        self._decided_tick[robot] = self._tick
        self._status[robot] = dyn.MOVING
        self._reason[robot] = dyn.NO_REASON
        self._decisions += 1

    def _anchor(self, robot: int) -> int:
        """The cell a new path starts from: the end of the segment the robot is on."""
        k = self._path_idx[robot]
        moving = self._seg_prog[robot] > 0 and k + 1 < self._path_len[robot]
        return int(self._path[robot, k + 1 if moving else k])

    def _set_path(self, robot: int, cells: np.ndarray) -> None:
        """Install a path that starts at the anchor, keeping the robot's place on its segment."""
        k = self._path_idx[robot]
        if self._seg_prog[robot] > 0 and k + 1 < self._path_len[robot]:
            cells = np.concatenate([[self._path[robot, k]], cells])
        else:
            self._seg_prog[robot] = 0.0
        self._path[robot, : cells.size] = cells
        self._path_len[robot] = cells.size
        self._path_idx[robot] = 0

    def _advance(self, first: bool = False) -> int:
        t0 = time.perf_counter()
        r = self._rays
        events, self._tick = dyn.advance(
            self._truth, self._maps, self._dead, self._own, self._global, self._global_dead, self._stamp,
            self._step_id, self._path, self._path_len, self._path_idx, self._seg_prog, self._goal,
            self._status, self._reason, self._distance, self._net,
            self._heard_cell, self._heard_goal, self._heard_tick,
            r.reach, r.rows, r.cols, r.nodes, r.parents, r.side_a, r.side_b, r.cell_of, r.cells,
            self._visible, self._seen, self._last_scan, self._clearance,
            self._comm2, self._step_cells, self.config.frontier_pipeline == "robust",
            self._min_size, self._witness, self._witness_until,
            self._tick, self._max_ticks, self._covered_count, first, self._progress, self._trail,
            self._counters, self._queue, self._index.dirty, self._index.tile_shift, self._index.margin,
            *self._block_args,
        )
        self.timings["ticks"] += time.perf_counter() - t0
        return events

    def _run(self) -> None:
        while True:
            events = self._advance()
            if events & dyn.EV_REPLAN:
                self._replan_blocked()
            if self.config.frontier_pipeline == "paper":
                self._check_paper_goals()
            if events & dyn.EV_COVERED and self._covered():
                self._finish()
                return
            if events & dyn.EV_CHECK and self._check_done():
                return
            if events & dyn.EV_TIME:
                self._truncate()
                return
            self._collect_requests()
            if self._asking:
                return
            if events & dyn.EV_STALL and self._stalled():
                if self._check_done():
                    return
                if self._stalled():  # nobody was woken for the smaller clusters: stuck for good
                    self._truncate()
                    return

    def _truncate(self) -> None:
        self._truncated = True
        self._asking = []
        self._targets.clear()

    def _stalled(self) -> bool:
        return bool(np.all(self._status == dyn.WAITING))

    def _check_paper_goals(self) -> None:
        """The paper's Canny frontiers are not local: test each goal's cluster on a fresh edge map."""
        for robot in np.flatnonzero(self._status == dyn.MOVING):
            if not self._paper_goal_live(int(robot)):
                self._status[robot] = dyn.IDLE
                self._reason[robot] = dyn.CLEARED

    def _paper_goal_live(self, robot: int) -> bool:
        cluster = self._goal_cluster[robot]
        if cluster is None:
            return False
        edges = self._index.frontier_mask(robot)
        return bool(edges.flat[cluster].any())

    def _goal_live(self, robot: int) -> bool:
        if self.config.frontier_pipeline == "paper":
            return self._paper_goal_live(robot)
        return bool(goal_is_live(self._maps[robot], self._dead[robot], int(self._goal[robot])))

    def _collect_requests(self) -> None:
        """Compute targets for the idle robots; those with none wait for their map to change."""
        self._asking = []
        for robot in np.flatnonzero(self._status == dyn.IDLE):
            robot = int(robot)
            if self._reason[robot] == dyn.REACHED and self._goal[robot] >= 0 and self._goal_live(robot):
                self._mark_dead(robot)
            dyn.turn_back_if_blocked(self._maps[robot], self._path, self._path_len, self._path_idx,
                                     self._seg_prog, robot, self.w, self._clearance)
            targets = self._index.robot_targets(robot, self._anchor(robot), self._min_size)
            self._goal[robot] = -1
            if len(targets):
                self._asking.append(robot)
                self._targets[robot] = targets
            else:
                self._status[robot] = dyn.WAITING
                self._reason[robot] = dyn.NO_REASON

    def _mark_dead(self, robot: int) -> None:
        """The robot stands at its goal and the frontier is still there: it cannot be cleared
        from here. Mark those frontier cells dead for the robot's network so no one returns."""
        goal = int(self._goal[robot])
        if self.config.frontier_pipeline == "paper":
            cells = self._goal_cluster[robot]
        else:
            cells = frontier_cells_near(self._maps[robot], self._dead[robot], goal)
        members = [j for j in range(self.n) if self._net[robot] >> j & 1]
        for j in members:
            self._dead[j].flat[cells] = 1
        self._global_dead.flat[cells] = 1
        self._index.touch([*members, self.n], cells)

    def _check_done(self) -> bool:
        """Exact check: is any frontier cluster of the global map reachable by some robot? Once only
        clusters under `min_frontier_size` are left they count, and the waiting robots look again."""
        t0 = time.perf_counter()
        reachable = self._index.reach(self.n, [self._anchor(robot) for robot in range(self.n)])
        t1 = time.perf_counter()
        targets = self._index.targets(self.n, reachable, self._min_size)
        if not len(targets) and self._min_size > 1:
            targets = self._index.targets(self.n, reachable, 1)
            if len(targets):
                self._min_size = 1
                waiting = self._status == dyn.WAITING
                self._status[waiting] = dyn.IDLE
                self._reason[waiting] = dyn.MAP_CHANGED
        self.timings["planning"] += t1 - t0
        self.timings["frontiers"] += time.perf_counter() - t1
        if len(targets):
            # A reachable target proves the episode goes on; trust it for a second only,
            # since newly seen obstacles can cut it off.
            self._witness = int(targets.cells[0])
            self._witness_until = self._tick + max(1, round(1.0 / self.config.dt_s))
            return False
        self._finish()
        return True

    def _set_coverage_space(self, space: np.ndarray) -> None:
        self._reachable = space
        self._n_reachable = int(space.sum())
        self._covered_count = self.config.covered_count(self._n_reachable, self.grid.resolution)

    def _covered(self) -> bool:
        """Is the completion rule met? A free cell seen outside the precomputed space (its line differs
        from the reversed one by a half-cell rounding) joins it first, so coverage never passes 1."""
        if self._covered_count < 0:
            return False
        extra = (self._global == FREE) & ~self._reachable
        if extra.any():
            self._set_coverage_space(self._reachable | extra)
        return self._covered_count <= self._counters[3]

    def _finish(self) -> None:
        self._terminated = True
        # Nothing left to explore; without the completion rule met that is its own outcome.
        self._exhausted = self._covered_count >= 0 and not self._covered()
        self._asking = []
        self._targets.clear()

    # ---------------------------------------------------------------- reward
    def _reward(self, start_tick: int, decisions: int) -> StepResult:
        cfg = self.config
        cell_area = self.grid.resolution**2
        new = float(self._counters[0] + self._counters[1]) * cell_area
        repeat = float(self._counters[2]) * cell_area
        elapsed = (self._tick - start_tick) * cfg.dt_s
        explored = self._progress[[start_tick, self._tick]] / self._n_reachable
        terms = reward_terms(cfg.reward, new, repeat, elapsed, decisions, self._terminated, *explored)
        return StepResult(
            reward=float(sum(terms.values())), new_area_m2=new, repeat_area_m2=repeat, elapsed_s=elapsed,
            decisions=decisions, completed=self._terminated and not self._exhausted,
            terminated=self._terminated,
            truncated=self._truncated, reward_terms=terms,
        )
