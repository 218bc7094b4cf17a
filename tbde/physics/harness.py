"""One exploration episode in MuJoCo: robots with inertia that scan, map, talk and drive to the goals the
planner API gives them (`tbde.planner.ExplorationPlanner`, any method).

Per control period: every robot's controller sets its wheel speeds, MuJoCo advances, and the harness records
motion and contacts. At the LiDAR rate each robot ray-casts a scan and folds it into its own log-odds map;
at the communication rate robots within range (and whoever they relay to) merge maps and hear each other's
pose and goal. A robot asks the planner for a goal when it has none, reached it, its goal stopped being a
frontier in its map, or its path is gone. What a robot plans on is its own map only.
"""

from __future__ import annotations

import math
import time

import cv2
import mujoco
import numpy as np

from tbde.config import need
from tbde.physics.control import PurePursuit, StuckMonitor, wheel_speeds, wrap
from tbde.physics.lidar import Lidar
from tbde.physics.mapping import LogOddsMap, merge
from tbde.physics.metrics import PhysicsMetrics
from tbde.physics.scene import build_scene, cell_to_xy, place_robots, xy_to_cell
from tbde.physics.sim_config import SimConfig
from tbde.planner import ExplorationPlanner, OccupancyGrid, TeamMessages
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.frontiers import goal_is_live
from tbde.world.maps import GridMap
from tbde.world.shortest_paths import PathsFrom, Planner, disk_kernel, nearest_traversable, traversable_mask


class PhysicsEpisode:
    """``PhysicsEpisode(grid, planner, config, starts, seed).run()`` -> PhysicsMetrics.

    ``starts``: (n, 2) start cells (row, col), e.g. the grid world's for the same seed (paired runs);
    headings are drawn from ``seed``. ``on_frame(episode)`` is called every ``frame_every_s`` of simulated
    time (videos)."""

    def __init__(self, grid: GridMap, planner: ExplorationPlanner, config: SimConfig, starts, seed: int = 0):
        self.grid, self.planner, self.config = grid, planner, config
        self.n = n = planner.n
        self.h, self.w = grid.shape
        self.res = res = grid.resolution
        phys = config.physics
        self.model, self.index = build_scene(grid, n, phys.robot, phys.timestep_s)
        self.data = mujoco.MjData(self.model)
        self.lidar = Lidar(self.model, self.index, phys.lidar)
        starts = np.asarray(starts, dtype=np.int64)
        need(starts.shape == (n, 2), "starts", f"an ({n}, 2) array of (row, col) cells", starts.shape)
        need(bool(((starts >= 0) & (starts < (self.h, self.w))).all()), "starts",
             f"cells inside the {self.h} x {self.w} map", starts.tolist())
        need(bool((~grid.occupied[starts[:, 0], starts[:, 1]]).all()), "starts", "free cells",
             starts.tolist())
        self.rng = np.random.default_rng([seed, config.seed_offset])
        x, y = cell_to_xy(starts[:, 0], starts[:, 1], self.h, res)
        yaw = self.rng.uniform(-np.pi, np.pi, n)
        place_robots(self.model, self.data, self.index, np.stack([x, y, yaw], axis=1))
        self._poses_at = None
        self.maps = [LogOddsMap((self.h, self.w), res, phys.mapping) for _ in range(n)]
        self.controllers = [PurePursuit(phys.robot, config.control) for _ in range(n)]
        self.monitors = [StuckMonitor(config.control) for _ in range(n)]
        self._search = Planner((self.h, self.w))
        self._kernel = disk_kernel(config.planning_radius_m / res)
        self._escape = max(1, int(math.ceil(3 * config.planning_radius_m / res)))
        self._body_cells = max(1, int(round(phys.robot.radius_m / res)))
        self._substeps = int(round(1.0 / (config.control.rate_hz * phys.timestep_s)))
        self._truth_free = ~grid.occupied
        self._no_dead = np.zeros(grid.shape, dtype=np.uint8)  # the harness marks no frontier dead
        self._check_fit(starts)
        # What each geom is, for counting contacts: a robot's index, -1 a wall, -2 anything else.
        root = self.model.body_rootid[self.model.geom_bodyid]
        self._floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._geom_code = np.full(self.model.ngeom, -2, dtype=np.int64)
        self._geom_code[self.index.wall_geom_ids] = -1
        for i, body in enumerate(self.index.body_ids):
            self._geom_code[root == body] = i
        _, labels = cv2.connectedComponents(self._truth_free.view(np.uint8), connectivity=4)
        self._reachable = np.isin(labels, np.unique(labels[starts[:, 0], starts[:, 1]]))
        self._n_reachable = int(self._reachable.sum())
        self.max_time_s = config.time_cap_s(self.h * self.w * res * res)
        self._reset_state()

    def _check_fit(self, starts: np.ndarray) -> None:
        """The robot (with its planning margin) must fit somewhere, and near every start."""
        truth = np.where(self._truth_free, FREE, OBSTACLE).astype(np.uint8)
        trav = traversable_mask(truth, self._kernel)
        radius = self.config.physics.robot.radius_m
        need(bool(trav.any()), "physics.robot.radius_m",
             f"small enough to fit the map's free space with safety_margin_m={self.config.safety_margin_m} "
             f"(no place on map {self.grid.name!r} is that far from every wall)", radius)
        for i, (r, c) in enumerate(starts):
            cell = nearest_traversable(trav, (r, c), self._escape)
            need(bool(trav.flat[cell]), "physics.robot.radius_m",
                 f"small enough for robot {i} to fit at its start {(int(r), int(c))} on map "
                 f"{self.grid.name!r}", radius)

    def _reset_state(self) -> None:
        n = self.n
        self.t = 0.0
        self.goal = np.full((n, 2), np.nan)  # metres
        self.path: list[np.ndarray | None] = [None] * n
        self.no_goal_since = np.full(n, -np.inf)  # when the planner last had nothing for the robot
        self.next_replan = np.zeros(n)
        self.stuck_on_goal = np.zeros(n, dtype=np.int64)
        self.yielding = np.zeros(n)
        self.heard_pos = np.full((n, n, 2), np.nan)
        self.heard_goal = np.full((n, n, 2), np.nan)
        self.heard_t = np.full((n, n), -np.inf)
        self.drift = np.zeros((n, 3))
        self.distance = np.zeros(n)
        self.trails: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        self.goal_log: list[tuple[float, int, float, float]] = []
        self.contacts: set[tuple[int, int]] = set()
        self.counts = {"wall": 0, "robot": 0, "stuck": 0, "decisions": 0}
        self.asking = set(range(n))
        self.exhausted = False
        self.networks = [[i] for i in range(n)]
        self.front = np.full(n, np.inf)  # free distance ahead in the last scan, less what was driven since
        self.rear = np.full(n, np.inf)  # ... and behind

    # ---------------------------------------------------------------- sensing
    def true_poses(self) -> np.ndarray:
        """(n, 3) x, y, yaw from the simulator; read once per physics time (a read-only array)."""
        if self._poses_at != self.data.time:
            self._poses = self.index.robot_poses(self.data)
            self._poses.setflags(write=False)
            self._poses_at = self.data.time
        return self._poses

    def estimated_poses(self) -> np.ndarray:
        return self.true_poses() + self.drift

    def _scan(self) -> None:
        est = self.estimated_poses()
        radius = self.config.physics.robot.radius_m
        angles = self.lidar.angles
        network = {i: members for members in self.networks for i in members}
        for i in range(self.n):
            ranges = self.lidar.scan(self.data, i, self.rng)
            # Returns off a teammate in contact (it said where it is) are no walls; others look like walls.
            mates = [j for j in network[i] if j != i]
            obstacle = np.ones(ranges.shape, dtype=bool)
            if mates:
                ex = est[i, 0] + ranges * np.cos(est[i, 2] + angles)
                ey = est[i, 1] + ranges * np.sin(est[i, 2] + angles)
                near = np.hypot(ex[:, None] - est[mates, 0], ey[:, None] - est[mates, 1]) < radius + 0.1
                obstacle = ~near.any(axis=1)
            self.maps[i].integrate(est[i], angles, ranges, self.config.physics.lidar.range_m, obstacle)
            # The free run straight ahead (a corridor as wide as the robot), for the controller's braking.
            ok = np.isfinite(ranges)
            ahead, side = ranges[ok] * np.cos(angles[ok]), ranges[ok] * np.sin(angles[ok])
            band = np.abs(side) < radius + 0.02
            front, rear = ahead[(ahead > 0) & band], -ahead[(ahead < 0) & band]
            self.front[i] = float(front.min()) if front.size else math.inf
            self.rear[i] = float(rear.min()) if rear.size else math.inf

    def _communicate(self, merge_maps: bool = True) -> None:
        """Networks: connected components of 'within comm range'. Members hear each other's pose and goal at
        every control period and merge their maps at the communication rate (``merge_maps``)."""
        poses = self.true_poses()
        d = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
        adjacent = d <= self.config.comm_range_m
        reach = adjacent.astype(np.int64)
        for _ in range(max(1, (self.n - 1).bit_length())):  # transitive closure by squaring (n <= 8)
            reach = np.minimum(reach @ reach, 1)
        label = reach.argmax(axis=1)  # each robot's network, named by its lowest member
        est = self.estimated_poses()
        self.networks = [list(np.flatnonzero(label == lab)) for lab in np.unique(label)]
        for members in self.networks:
            if merge_maps and len(members) > 1:
                merged = merge([self.maps[i].logodds for i in members])
                for i in members:
                    self.maps[i].logodds[...] = merged
            for i in members:
                self.heard_pos[i, members] = est[members, :2]
                self.heard_goal[i, members] = self.goal[members]
                self.heard_t[i, members] = self.t

    def messages(self) -> TeamMessages:
        age = np.where(np.isfinite(self.heard_t), self.t - self.heard_t, np.inf)
        return TeamMessages(self.heard_pos.copy(), self.heard_goal.copy(), np.maximum(age, 0.0))

    def grid_message(self, robot: int) -> OccupancyGrid:
        data = self.maps[robot].to_occupancy_grid()[::-1]  # ROS rows start at the origin
        return OccupancyGrid(np.ascontiguousarray(data), self.w, self.h, self.res)

    def known_map(self, robot: int) -> np.ndarray:
        """The robot's map in the world's encoding (what the planner sees)."""
        m = self.maps[robot]
        out = np.full((self.h, self.w), UNKNOWN, dtype=np.uint8)
        out[m.free()] = FREE
        out[m.occupied()] = OBSTACLE
        return out

    # --------------------------------------------------------------- planning
    def _cell(self, xy) -> tuple[int, int]:
        r, c = xy_to_cell(np.array([xy[0]]), np.array([xy[1]]), self.h, self.res)
        return int(np.clip(r[0], 0, self.h - 1)), int(np.clip(c[0], 0, self.w - 1))

    def _plan_path(self, robot: int, known: np.ndarray | None = None) -> bool:
        """A shortest path on the robot's own map, inflated by the planning radius: around the teammates close
        by if there is one, else through them (they move; the one giving way waits). False if none."""
        known = self.known_map(robot) if known is None else known
        return self._search_path(robot, known, around_teammates=True) or self._search_path(robot, known)

    def _search_path(self, robot: int, known: np.ndarray, around_teammates: bool = False) -> bool:
        mates = self._teammates_near(robot, 3.0) if around_teammates else ()
        if len(mates):  # teammates close by (it heard where) are obstacles for the path search
            known = known.copy()
            rows, cols = xy_to_cell(mates[:, 0], mates[:, 1], self.h, self.res)
            for r, c in zip(np.clip(rows, 0, self.h - 1), np.clip(cols, 0, self.w - 1), strict=True):
                cv2.circle(known, (int(c), int(r)), self._body_cells, int(OBSTACLE), -1)
        trav = traversable_mask(known, self._kernel)
        pose = self.estimated_poses()[robot]
        source = nearest_traversable(trav, self._cell(pose), self._escape)
        goal_rc = self._cell(self.goal[robot])
        goal = goal_rc[0] * self.w + goal_rc[1]
        paths = PathsFrom(self._search, trav, source)
        if not paths.reachable.flat[goal]:
            return False
        cells = paths.path_to(goal)
        x, y = cell_to_xy(cells // self.w, cells % self.w, self.h, self.res)
        self.path[robot] = np.concatenate([np.stack([x, y], axis=1), self.goal[robot][None]])
        self.next_replan[robot] = self.t + self.config.replan_s
        return True

    def _drop_goal(self, robot: int) -> None:
        self.goal[robot] = np.nan
        self.path[robot] = None
        self.asking.add(robot)

    def _decide(self) -> None:
        """Ask the planner for the robots that need a goal (those that got none retry every retry_s)."""
        asking = sorted(i for i in self.asking if self.t - self.no_goal_since[i] >= self.config.retry_s)
        if not asking:
            return
        if len(self.asking) == self.n:  # the whole team waits: all ask in one round, so that it can end
            asking = sorted(self.asking)
        est = self.estimated_poses()
        grids = [self.grid_message(i) for i in range(self.n)]
        goals = self.planner.plan(grids, est, self.messages(), asking=asking, time_s=self.t)
        for robot, goal in goals.items():
            if goal is None:
                self.no_goal_since[robot] = self.t
                continue
            self.goal[robot] = goal
            self.counts["decisions"] += 1
            self.goal_log.append((self.t, robot, float(goal[0]), float(goal[1])))
            self.stuck_on_goal[robot] = 0
            self.monitors[robot].pause()
            if self._plan_path(robot):
                self.asking.discard(robot)
                self.no_goal_since[robot] = -np.inf
            else:  # the planner's target is not reachable with the safety margin: try again later
                self.goal[robot] = np.nan
                self.no_goal_since[robot] = self.t
        # The team has nothing left: every robot asked and got nothing in this round.
        self.exhausted = len(self.asking) == self.n and all(goals.get(i, 0) is None for i in range(self.n))

    def _check_goals(self) -> None:
        """After a scan: reached goals, goals no longer on a frontier, paths to replan."""
        est = self.estimated_poses()
        tol = self.config.control.goal_tolerance_m
        for i in range(self.n):
            if i in self.asking or self.monitors[i].recovering:
                continue
            if math.hypot(*(est[i, :2] - self.goal[i])) <= tol:
                self._drop_goal(i)
                continue
            known = self.known_map(i)
            r, c = self._cell(self.goal[i])
            if not goal_is_live(known, self._no_dead, r * self.w + c):
                self._drop_goal(i)
            elif self.t >= self.next_replan[i] and not self._plan_path(i, known):
                self._drop_goal(i)

    # ---------------------------------------------------------------- control
    def _teammates_near(self, robot: int, within_m: float, below: int | None = None) -> np.ndarray:
        """(k, 2) positions of the teammates the robot heard from in the last second within ``within_m``;
        with ``below``: only those with a lower index under way (a goal heard): it gives way to them."""
        heard = (self.t - self.heard_t[robot] <= 1.0) & (np.arange(self.n) != robot)
        if below is not None:
            heard &= (np.arange(self.n) < below) & np.isfinite(self.heard_goal[robot, :, 0])
        pos = self.heard_pos[robot, heard]
        me = self.estimated_poses()[robot, :2]
        return pos[np.hypot(*(pos - me).T) <= within_m] if len(pos) else pos

    def _blocked_by_teammate(self, robot: int) -> bool:
        """A teammate it heard from with a lower index (right of way) stands on the next metre of its path."""
        path = self.path[robot]
        mates = self._teammates_near(robot, self.config.control.yield_distance_m + 1.0, below=robot)
        if path is None or not len(mates):
            return False
        me = self.estimated_poses()[robot, :2]
        ahead = path[np.hypot(*(path - me).T) <= 1.0]
        if not len(ahead):
            return False
        gap = np.hypot(ahead[:, None, 0] - mates[None, :, 0], ahead[:, None, 1] - mates[None, :, 1])
        return bool((gap < 2 * self.config.physics.robot.radius_m + 0.1).any())

    def _control(self) -> None:
        poses = self.estimated_poses()
        robot_cfg = self.config.physics.robot
        dt = 1.0 / self.config.control.rate_hz
        for i in range(self.n):
            ctl, mon = self.controllers[i], self.monitors[i]
            if mon.recovering:
                v, w = mon.recovery_command()
                # Back up only where the last scan saw room behind; otherwise turn on the spot.
                v, w = ctl.drive(v if self.rear[i] > self.config.control.stop_distance_m + 0.1 else 0.0, w)
                if not mon.recovering and i not in self.asking and not self._plan_path(i):
                    self._drop_goal(i)
            elif i in self.asking or self.path[i] is None:
                mon.pause()
                v, w = ctl.stop()
            elif self._blocked_by_teammate(i):
                # Wait, and look for a way around it (teammates are obstacles in the path search).
                mon.pause()
                self.yielding[i] += dt
                v, w = ctl.stop()
                # (at most every half second: the last plan was at next_replan - replan_s)
                if self.t >= self.next_replan[i] - self.config.replan_s + 0.5 and not self._plan_path(i):
                    self._drop_goal(i)
                elif self.yielding[i] >= self.config.control.max_yield_s:
                    self.yielding[i] = 0.0
                    self._stuck(i)
            else:
                self.yielding[i] = 0.0
                v, w = ctl.command(poses[i], self.path[i], self.front[i])
                if mon.update(poses[i]):
                    self._stuck(i, started=True)
            left, right = wheel_speeds(v, w, robot_cfg)
            self.data.ctrl[self.index.actuator_ids[i]] = (left, right)

    def _stuck(self, robot: int, started: bool = False) -> None:
        self.counts["stuck"] += 1
        if not started:
            self.monitors[robot].start_recovery()
        self.stuck_on_goal[robot] += 1
        if self.stuck_on_goal[robot] >= self.config.max_stuck_per_goal:
            self._drop_goal(robot)

    def _touching(self, now: set) -> None:
        """Add the pairs touching at this physics step to ``now``: (robot, robot), (robot, -1) for a wall."""
        geoms = self.data.contact.geom[:self.data.ncon]
        if np.count_nonzero(geoms == self._floor) == len(geoms):  # wheels and casters on the floor only
            return
        code = np.sort(self._geom_code[geoms], axis=1)  # robot index, -1 wall, -2 other
        for lo, hi in code[code[:, 0] >= -1].tolist():
            if lo >= 0 and lo != hi:
                now.add((lo, hi))
            elif lo == -1 and hi >= 0:
                now.add((hi, -1))

    def _record_contacts(self, now: set) -> None:
        """``now``: the pairs that touched at any physics step of the control period (brief knocks count)."""
        for pair in now - self.contacts:
            self.counts["robot" if pair[1] >= 0 else "wall"] += 1
        self.contacts = now

    def _odometry(self, before: np.ndarray, after: np.ndarray) -> None:
        sigma = self.config.odometry_noise
        if sigma <= 0:
            return
        step = np.hypot(*(after[:, :2] - before[:, :2]).T)
        turn = np.abs(wrap(after[:, 2] - before[:, 2]))
        self.drift[:, :2] += self.rng.normal(0.0, 1.0, (self.n, 2)) * sigma * step[:, None]
        self.drift[:, 2] += self.rng.normal(0.0, 1.0, self.n) * sigma * turn

    # ------------------------------------------------------------------- run
    def run(self, on_frame=None, frame_every_s: float = 0.5) -> PhysicsMetrics:
        cfg = self.config
        dt = 1.0 / cfg.control.rate_hz
        every = {"scan": max(1, round(cfg.control.rate_hz / cfg.physics.lidar.rate_hz)),
                 "comm": max(1, round(cfg.control.rate_hz / cfg.comm_rate_hz)),
                 "frame": max(1, round(frame_every_s * cfg.control.rate_hz))}
        wall0 = time.perf_counter()
        max_steps = int(math.floor(self.max_time_s / dt + 1e-9))
        outcome = "truncated"
        self._scan()
        self._communicate()
        poses = self.true_poses()
        self._trail(poses)
        if on_frame is not None:
            on_frame(self)
        for step in range(1, max_steps + 1):
            self._decide()
            if self.exhausted:
                outcome = "completed" if self.coverage() >= cfg.completion_coverage else "exhausted"
                break
            self._control()
            touched: set[tuple[int, int]] = set()
            for _ in range(self._substeps):
                mujoco.mj_step(self.model, self.data)
                self._touching(touched)
            self.t = step * dt
            after = self.true_poses()
            delta = after[:, :2] - poses[:, :2]
            self.distance += np.hypot(*delta.T)
            forward = delta[:, 0] * np.cos(poses[:, 2]) + delta[:, 1] * np.sin(poses[:, 2])
            self.front -= forward
            self.rear += forward
            self._odometry(poses, after)
            poses = after
            self._record_contacts(touched)
            self._trail(poses)
            if step % every["scan"] == 0:
                self._scan()
                self._check_goals()
            merge_now = step % every["comm"] == 0
            self._communicate(merge_maps=merge_now)
            if merge_now and self.coverage() >= cfg.completion_coverage:
                outcome = "completed"
                break
            if on_frame is not None and step % every["frame"] == 0:
                on_frame(self)
        if on_frame is not None:
            on_frame(self)
        return PhysicsMetrics(
            outcome=outcome, time_s=self.t, distance_m=float(self.distance.sum()), coverage=self.coverage(),
            map_agreement=min(self.map_agreement()), wall_collisions=self.counts["wall"],
            robot_collisions=self.counts["robot"], stuck_events=self.counts["stuck"],
            decisions=self.counts["decisions"], wall_s=time.perf_counter() - wall0,
            trajectories=[np.array(t) for t in self.trails], goals=list(self.goal_log))

    def _trail(self, poses: np.ndarray) -> None:
        for i in range(self.n):
            self.trails[i].append((float(poses[i, 0]), float(poses[i, 1])))

    # --------------------------------------------------------------- metrics
    def team_map(self) -> np.ndarray:
        """The log-odds of everything the team knows (what a server merging every map would hold)."""
        return merge([m.logodds for m in self.maps])

    def coverage(self) -> float:
        cfg = self.config.physics.mapping
        free = self.team_map() <= np.float32(cfg.l_free)
        return float((free & self._truth_free & self._reachable).sum()) / self._n_reachable

    def map_agreement(self) -> list[float]:
        """Per robot: the share of the cells its map calls known that the ground truth agrees with."""
        out = []
        for m in self.maps:
            free, occ = m.free(), m.occupied()
            known = int(free.sum() + occ.sum())
            right = int((free & self._truth_free).sum() + (occ & ~self._truth_free).sum())
            out.append(right / known if known else 1.0)
        return out
