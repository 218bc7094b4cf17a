"""`ExplorationPlanner`: the one deployable call of every method: maps and poses in, goals in metres out.

A ROS node wraps it in a few lines (docs/planner.md): convert each robot's ``nav_msgs/OccupancyGrid`` to an
`OccupancyGrid`, pass the poses and what each robot last heard from its teammates, send each returned goal to
``move_base``. The physics harness (`tbde.physics`) is its first user. One planner serves one team for one
episode: it remembers the goals it gave, when, and the frontier cells a robot stood at and could not clear.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tbde.config import need
from tbde.methods.registry import METHODS, make_method
from tbde.planner.occupancy import FREE_THRESHOLD, OCCUPIED_THRESHOLD, OccupancyGrid, is_integer, is_real
from tbde.planner.snapshot import DecisionSnapshot
from tbde.world.cells import FREE, UNKNOWN
from tbde.world.config import WorldConfig
from tbde.world.frontiers import frontier_cells_near, frontier_targets, goal_is_live
from tbde.world.shortest_paths import (
    PathsFrom,
    Planner,
    disk_kernel,
    disk_offsets,
    nearest_traversable,
    traversable_mask,
)
from tbde.world.types import GoalError

#: How far (in robot radii) the planner looks for a free place to start a path when the robot's own cell is
#: blocked in its map (a robot hugging a wall stands inside the wall's inflation).
ESCAPE_RADII = 3.0


def _real_array(value, field: str) -> np.ndarray:
    """``value`` as a float64 array; bools, strs and ragged lists fail naming ``field``."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):  # ragged
        raw = None
    need(raw is not None and raw.dtype.kind in "iuf", field, "an array of numbers (not bools or strs)",
         f"a ragged {type(value).__name__}" if raw is None else f"dtype {raw.dtype}")
    return raw.astype(np.float64)


@dataclass(frozen=True)
class TeamMessages:
    """What each robot last heard from each teammate, in metres: ``position`` (n, n, 2) and ``goal`` (n, n, 2)
    (NaN where never heard / no goal), ``age_s`` (n, n) seconds since (inf: never; 0: in contact now).
    Row i is robot i's knowledge; its own entry is itself, heard now. `ExplorationPlanner.plan` checks them
    against the map: a position heard (finite age) and every goal that is not (NaN, NaN) inside it."""

    position: np.ndarray
    goal: np.ndarray
    age_s: np.ndarray

    def __post_init__(self):
        pos, goal, age = (_real_array(getattr(self, name), f"messages.{name}")
                          for name in ("position", "goal", "age_s"))
        n = age.shape[0] if age.ndim == 2 else -1
        need(age.ndim == 2 and age.shape == (n, n), "messages.age_s", "an (n, n) array", age.shape)
        need(pos.shape == (n, n, 2), "messages.position", f"shape ({n}, {n}, 2)", pos.shape)
        need(goal.shape == (n, n, 2), "messages.goal", f"shape ({n}, {n}, 2)", goal.shape)
        need(not np.isnan(age).any() and (age >= 0).all(), "messages.age_s", ">= 0 (inf: never heard)",
             age[np.isnan(age) | (age < 0)][:3])
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "age_s", age)

    @classmethod
    def in_contact(cls, poses, goals=None) -> TeamMessages:
        """Everyone hears everyone now (unlimited communication): ``goals`` (n, 2), NaN for none."""
        poses = np.asarray(poses, dtype=np.float64)[:, :2]
        n = len(poses)
        goals = np.full((n, 2), np.nan) if goals is None else np.asarray(goals, dtype=np.float64)
        return cls(np.broadcast_to(poses, (n, n, 2)).copy(), np.broadcast_to(goals, (n, n, 2)).copy(),
                   np.zeros((n, n)))


class ExplorationPlanner:
    """``ExplorationPlanner(method, n_robots, ...)``; ``plan(grids, poses, messages, asking)`` -> goals.

    ``method``: any name of `tbde.methods.METHODS` (``tbde_net`` / ``dme_drl`` take ``checkpoint=``, None: the
    shipped one); ``method_params``: its constructor's keywords. The world parameters the methods read (robot
    radius, sensor range for information gain, communication range, speed, frontier pipeline and minimum
    cluster size) are those of the grid world unless given. Cells at or above ``occupied_threshold`` percent
    are obstacles, at or below ``free_threshold`` free, the rest unknown.

    Examples:
        A 3 m x 3 m map at 0.1 m a cell whose left half the team has seen; robot 0 asks for a goal and gets
        the frontier cell nearest it, on the edge of the known half, in metres:

        >>> import numpy as np
        >>> from tbde.planner import ExplorationPlanner, OccupancyGrid, TeamMessages
        >>> data = np.full((30, 30), -1, dtype=np.int8)  # ROS: -1 unknown, 0..100 occupancy in percent
        >>> data[:, :15] = 0  # the left half seen free
        >>> data[[0, -1], :15] = 100  # with walls around it
        >>> data[:, 0] = 100
        >>> grid = OccupancyGrid(data, width=30, height=30, resolution=0.1)
        >>> planner = ExplorationPlanner("nearest_frontier", n_robots=2)
        >>> poses = [(0.5, 1.5), (0.5, 0.5)]  # x, y in metres
        >>> goals = planner.plan([grid, grid], poses, TeamMessages.in_contact(poses), asking=[0])
        >>> {r: (round(x, 2), round(y, 2)) for r, (x, y) in goals.items()}
        {0: (1.45, 1.55)}
        >>> int(data[15, 14]), int(data[15, 15])  # the goal's cell (iy 15, ix 14) is free, beside unknown
        (0, -1)

        A map with nothing left to explore gives None, and a wrong input is refused naming the field:

        >>> walls = np.zeros((30, 30), dtype=np.int8)
        >>> walls[[0, -1], :] = walls[:, [0, -1]] = 100
        >>> planner.reset()  # a new episode
        >>> planner.plan([OccupancyGrid(walls, 30, 30, 0.1)] * 2, poses)
        {0: None, 1: None}
        >>> planner.plan([grid, grid], [(0.5, 1.5), (9.0, 0.5)])  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        tbde.config.ConfigError: poses[1] must be inside the map ...
    """

    def __init__(self, method: str = "nearest_frontier", n_robots: int = 2, *, robot_radius_m: float = 0.15,
                 sensor_range_m: float = 12.0, comm_range_m: float = 5.0, speed_mps: float = 1.0,
                 frontier_pipeline: str = "robust", min_frontier_size: int | None = None,
                 occupied_threshold: int = OCCUPIED_THRESHOLD, free_threshold: int = FREE_THRESHOLD,
                 method_params: dict | None = None):
        need(isinstance(method, str) and method.split(":", 1)[0] in METHODS, "method",
             f"one of {sorted(METHODS)}", method)
        need(0 <= free_threshold < occupied_threshold <= 100, "free_threshold / occupied_threshold",
             "0 <= free_threshold < occupied_threshold <= 100", (free_threshold, occupied_threshold))
        self.config = WorldConfig(n_robots=n_robots, sensor_range_m=sensor_range_m, comm_range_m=comm_range_m,
                                  speed_mps=speed_mps, robot_radius_m=robot_radius_m,
                                  frontier_pipeline=frontier_pipeline, min_frontier_size=min_frontier_size)
        self.n = n_robots
        self.thresholds = (int(occupied_threshold), int(free_threshold))
        self.method_name = method
        self.method = make_method(method, **(method_params or {}))
        self.reset()

    def reset(self) -> None:
        """A new episode (on any map): forget the goals given, the frontier cells found dead, the episode's
        frame (shape, resolution, origin) and its clock."""
        self.method.reset(self.n)
        self._frame = None  # the next plan() takes its maps' frame as the episode's
        self._time_s = 0.0  # the clock of the episode's last plan(): time_s never goes back
        self._goal = np.full(self.n, -1, dtype=np.int64)  # flat cells
        self._decided_s = np.zeros(self.n)
        self._dead = None

    # ------------------------------------------------------------------ the call
    def plan(self, grids: Sequence[OccupancyGrid], poses, messages: TeamMessages | None = None,
             asking: Sequence[int] | None = None, time_s: float = 0.0
             ) -> dict[int, tuple[float, float] | None]:
        """Goals (x, y) in metres for the robots in ``asking`` (default: all); None for a robot that has no
        reachable frontier left in its map. ``grids``: each robot's map, all in one frame, the episode's (the
        first call's; `reset` starts an episode in another); ``poses`` (n, 2) or (n, 3) metres (yaw unused),
        inside the map; ``messages``: None means everyone in contact, with no goals heard; ``time_s``: the
        episode's clock, >= 0 and never going back. Bad input raises `ConfigError` naming the field, before
        anything changes; a method giving a goal off the robot's frontier targets raises `GoalError`."""
        grids, poses, asking, time_s = self._check_inputs(grids, poses, asking, time_s)
        frame = grids[0]
        if messages is None:
            messages = TeamMessages.in_contact(poses)
        self._check_messages(frame, messages)
        h, w = frame.shape
        if self._frame is None:
            self._start_episode(frame)
        self._time_s = time_s
        cells = np.array([frame.cell_of(p) for p in poses], dtype=np.int64)
        maps = np.stack([self._known(g, cells[i]) for i, g in enumerate(grids)])
        heard_cell, heard_goal = self._heard_cells(frame, messages)
        targets = {}
        for robot in asking:
            self._mark_dead_goal(robot, maps[robot], cells[robot], messages.age_s[robot])
            found = self._targets(maps[robot], cells[robot], robot)
            if found is not None:
                targets[robot] = found
        goals_rc = np.where(self._goal[:, None] >= 0, np.stack(np.divmod(self._goal, w), axis=1), -1)
        snapshot = DecisionSnapshot(maps, cells, heard_cell, heard_goal, messages.age_s, targets, goals_rc,
                                    np.maximum(time_s - self._decided_s, 0.0), self.config, frame.resolution,
                                    time_s)
        chosen = self.method.goals(snapshot) if targets else {}
        self._check_chosen(chosen, targets, w)
        out: dict[int, tuple[float, float] | None] = {}
        for robot in asking:
            if robot in chosen:
                cell = int(chosen[robot])
                self._goal[robot], self._decided_s[robot] = cell, time_s
                out[robot] = frame.centre_of(*divmod(cell, w))
            else:
                self._goal[robot] = -1
                out[robot] = None
        return out

    def _start_episode(self, frame: OccupancyGrid) -> None:
        """The first plan() of an episode: its frame, and what depends on it (the inflation in its cells)."""
        h, w = frame.shape
        radius = self.config.robot_radius_m / frame.resolution
        need(radius <= max(h, w), "grids[0].resolution",
             f"at least robot_radius_m / max(height, width) = {self.config.robot_radius_m / max(h, w)} m "
             f"(the robot must span at most the map's {max(h, w)} cells)", frame.resolution)
        try:
            self.method.check_task(self.n, (h, w))
        except ValueError as err:
            need(False, "grids", f"maps that method {self.method_name} can run ({err})", frame.shape)
        self._frame = frame
        self._planner = Planner((h, w))
        self._dead = np.zeros((self.n, h, w), dtype=np.uint8)
        self._res = frame.resolution
        self._kernel, self._footprint = disk_kernel(radius), disk_offsets(radius)

    def _check_inputs(self, grids, poses, asking, time_s):
        need(isinstance(grids, Sequence) and not isinstance(grids, str | bytes), "grids",
             f"a sequence of one OccupancyGrid per robot ({self.n})", type(grids).__name__)
        grids = list(grids)
        need(len(grids) == self.n, "grids", f"one OccupancyGrid per robot ({self.n})", len(grids))
        for i, g in enumerate(grids):
            need(isinstance(g, OccupancyGrid), f"grids[{i}]", "an OccupancyGrid", type(g).__name__)
            need(g.same_frame(grids[0]), f"grids[{i}]", f"in the frame of grids[0] ({grids[0].frame()})",
                 g.frame())
        frame = grids[0]
        need(self._frame is None or frame.same_frame(self._frame), "grids",
             f"in this episode's frame ({self._frame.frame() if self._frame else None}; call reset() to "
             "start an episode in another)", frame.frame())
        poses = _real_array(poses, "poses")
        need(poses.ndim == 2 and poses.shape[0] == self.n and poses.shape[1] in (2, 3), "poses",
             f"an ({self.n}, 2) or ({self.n}, 3) array of x, y[, yaw] in metres", poses.shape)
        need(bool(np.isfinite(poses).all()), "poses", "finite numbers", poses)
        for i, p in enumerate(poses):
            need(bool(frame.contains(p[:2])), f"poses[{i}]", f"inside the map ({frame.extent()})",
                 tuple(float(v) for v in p[:2]))
        need(is_real(time_s) and math.isfinite(time_s) and time_s >= 0, "time_s",
             "a finite number of seconds >= 0 (not a bool or str)", time_s)
        need(time_s >= self._time_s, "time_s", f">= {self._time_s}, the time of this episode's last plan() "
             "(the clock does not go back; call reset() to start a new episode)", time_s)
        return grids, poses, self._check_asking(asking), float(time_s)

    def _check_asking(self, asking) -> list[int]:
        if asking is None:
            return list(range(self.n))
        listed = isinstance(asking, Sequence | set | frozenset) and not isinstance(asking, str | bytes)
        need(listed or (isinstance(asking, np.ndarray) and asking.ndim == 1), "asking",
             "None (all) or a sequence of robot indices, e.g. [0, 2]", asking)
        asking = list(asking)
        for k, a in enumerate(asking):
            need(is_integer(a) and 0 <= a < self.n, f"asking[{k}]",
                 f"a robot index: an integer in 0..{self.n - 1} (not a bool, float or str)", a)
        asking = sorted(int(a) for a in asking)
        need(len(set(asking)) == len(asking), "asking", f"distinct robot indices in 0..{self.n - 1}", asking)
        return asking

    def _check_messages(self, frame: OccupancyGrid, messages) -> None:
        """Messages in the map's frame: a position for every teammate heard (finite age) and only (NaN, NaN)
        for one never heard; a goal inside the map or (NaN, NaN) for none."""
        need(isinstance(messages, TeamMessages), "messages", "a TeamMessages (None: everyone in contact)",
             type(messages).__name__)
        need(messages.age_s.shape == (self.n, self.n), "messages", f"arrays for {self.n} robots",
             messages.age_s.shape)
        never = ~np.isfinite(messages.age_s)
        for name, xy, blank, allowed in (
                ("position", messages.position, never,
                 "NaN only where never heard (age_s inf)"),
                ("goal", messages.goal, np.ones_like(never), "(NaN, NaN) for no goal")):
            bad = ~(frame.contains(xy) | (np.isnan(xy).all(axis=-1) & blank))
            if bad.any():
                i, j = (int(v) for v in np.argwhere(bad)[0])
                need(False, f"messages.{name}[{i}][{j}]",
                     f"(x, y) inside the map ({frame.extent()}); {allowed}",
                     tuple(float(v) for v in xy[i, j]))

    def _check_chosen(self, chosen, targets: dict, w: int) -> None:
        """The bug guard: a goal for every robot with targets, and each one of that robot's targets."""
        name = self.method_name
        if not isinstance(chosen, dict):
            raise GoalError(f"method {name} returned a {type(chosen).__name__}, not a dict of goals (a bug "
                            "in the method)")
        extra = sorted(str(r) for r in chosen if r not in targets)
        if extra:
            raise GoalError(f"method {name} gave goals to robots {extra}, which have no frontier targets or "
                            f"did not ask (asking with targets: {sorted(targets)}; a bug in the method)")
        for robot, found in targets.items():
            if robot not in chosen:
                raise GoalError(f"method {name} gave no goal for robot {robot}, which asked and has "
                                f"{len(found)} frontier targets (a bug in the method)")
            cell = chosen[robot]
            if not (is_integer(cell) and bool((found.cells == int(cell)).any())):
                where = f" (cell {divmod(int(cell), w)})" if is_integer(cell) else ""
                raise GoalError(f"method {name} gave robot {robot} the goal {cell!r}{where}, which is not "
                                "one of its frontier targets; the planner gives only those (a bug in the "
                                "method)")

    # --------------------------------------------------------------- internals
    def _known(self, grid: OccupancyGrid, cell) -> np.ndarray:
        """The robot's map in the world's encoding; the disk it stands on counts as free where unknown (a
        robot knows the floor under it, and its own LiDAR cannot see there)."""
        known = grid.known_map(*self.thresholds)
        rr, cc = self._footprint[:, 0] + cell[0], self._footprint[:, 1] + cell[1]
        inside = (rr >= 0) & (rr < known.shape[0]) & (cc >= 0) & (cc < known.shape[1])
        rr, cc = rr[inside], cc[inside]
        unknown = known[rr, cc] == UNKNOWN
        known[rr[unknown], cc[unknown]] = FREE
        return known

    def _source(self, traversable: np.ndarray, cell) -> int:
        reach = max(1, int(math.ceil(ESCAPE_RADII * self.config.robot_radius_m / self._res)))
        return nearest_traversable(traversable, cell, reach)

    def _targets(self, known: np.ndarray, cell, robot: int):
        trav = traversable_mask(known, self._kernel)
        paths = PathsFrom(self._planner, trav, self._source(trav, cell))
        found = frontier_targets(known, paths.reachable, self.config.frontier_pipeline,
                                 self.config.frontier_cells(self._res), self._dead[robot], paths)
        return found if len(found) else None

    def _mark_dead_goal(self, robot: int, known: np.ndarray, cell, age_s: np.ndarray) -> None:
        """As the grid world does: a robot asking again on the cell of its goal whose frontier is still there
        cannot clear it from here; its frontier cells are dead for it and the teammates in contact."""
        goal = int(self._goal[robot])
        h, w = known.shape
        if goal < 0 or goal != int(cell[0]) * w + int(cell[1]) or self.config.frontier_pipeline != "robust":
            return
        if not goal_is_live(known, self._dead[robot], goal):
            return
        cells = frontier_cells_near(known, self._dead[robot], goal)
        for j in np.flatnonzero(age_s == 0.0):
            self._dead[j].flat[cells] = 1

    def _heard_cells(self, frame: OccupancyGrid, messages: TeamMessages):
        h, w = frame.shape

        def to_cells(xy):
            out = np.full(xy.shape[:2] + (2,), -1, dtype=np.int64)
            ok = np.isfinite(xy).all(axis=-1)
            rows, cols = frame.cells_of(np.where(ok[..., None], xy, 0.0))
            ok &= (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
            out[ok, 0], out[ok, 1] = rows[ok], cols[ok]
            return out

        cell = to_cells(messages.position)
        cell[~np.isfinite(messages.age_s)] = -1
        return cell, to_cells(messages.goal)

