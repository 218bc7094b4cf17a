"""The read side of `ExplorationWorld`: what each robot knows, the server's view, and the metrics.

`DecisionQueries` is the read side as a contract: what a method (and the observation builder,
`tbde.envs.observation.observe`) may ask about what each robot knows when goals are due.
`WorldQueries` implements it over the world's state arrays (a base class of `ExplorationWorld`;
nothing here changes them), `tbde.planner.snapshot.DecisionSnapshot` over state given from outside.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from tbde.world import dynamics as dyn
from tbde.world.cells import FREE
from tbde.world.config import WorldConfig
from tbde.world.frontiers import FrontierTargets
from tbde.world.types import EpisodeMetrics, GoalError, RobotView

#: The keys of `DecisionQueries.teammates`: last heard (row, col) cell and goal, and the age in seconds.
HEARD_CELL, HEARD_GOAL, HEARD_AGE = "cell", "goal", "age_s"


@runtime_checkable
class DecisionQueries(Protocol):
    """What a method may ask about the team when goals are due: each robot's own knowledge
    (``view``, ``local_map``, ``targets``, ``teammates``, ``decision_age_s``), who is asking, and
    the server's view (``global_map``, ``cells``, ``goals``, ``remaining_path``) that only the
    centralised critics' observations read. ``n`` robots on ``h`` x ``w`` cells of ``resolution`` m."""

    n: int
    h: int
    w: int
    config: WorldConfig

    @property
    def done(self) -> bool: ...
    @property
    def asking(self) -> list[int]: ...
    @property
    def time_s(self) -> float: ...
    @property
    def resolution(self) -> float: ...
    @property
    def global_map(self) -> np.ndarray: ...
    def targets(self, robot: int) -> FrontierTargets: ...
    def view(self, robot: int) -> RobotView: ...
    def local_map(self, robot: int) -> np.ndarray: ...
    def cells(self) -> np.ndarray: ...
    def goals(self) -> np.ndarray: ...
    def teammates(self, robot: int) -> dict[str, np.ndarray]: ...
    def decision_age_s(self) -> np.ndarray: ...
    def remaining_path(self) -> np.ndarray: ...


def robot_view(q: DecisionQueries, robot: int) -> RobotView:
    """Everything an asking robot knows (see RobotView), from the public queries alone."""
    targets = q.targets(robot)
    heard = q.teammates(robot)
    r, c = (int(v) for v in q.cells()[robot])
    return RobotView(robot=robot, time_s=q.time_s, cell=(r, c), local_map=q.local_map(robot), targets=targets,
                     teammate_cell=heard[HEARD_CELL], teammate_goal=heard[HEARD_GOAL],
                     teammate_age_s=heard[HEARD_AGE], resolution=q.resolution, config=q.config)


class WorldQueries:
    """`DecisionQueries` (and the metrics) over `ExplorationWorld`'s state arrays."""

    # --------------------------------------------------------------- queries
    @property
    def done(self) -> bool:
        return self._terminated or self._truncated

    @property
    def asking(self) -> list[int]:
        """Robots that need a goal now (each has at least one target)."""
        return list(self._asking)

    @property
    def time_s(self) -> float:
        return self._tick * self.config.dt_s

    def targets(self, robot: int) -> FrontierTargets:
        """The frontier targets of an asking robot, from its own map."""
        if robot not in self._targets:
            raise GoalError(f"robot {robot} is not asking for a goal (asking: {self._asking})")
        return self._targets[robot]

    @property
    def resolution(self) -> float:
        """Metres per cell."""
        return self.grid.resolution

    def view(self, robot: int) -> RobotView:
        """Everything an asking robot knows (see RobotView)."""
        return robot_view(self, robot)

    def local_map(self, robot: int) -> np.ndarray:
        """Robot's map in the paper's encoding (read-only view)."""
        view = self._maps[robot].view()
        view.setflags(write=False)
        return view

    @property
    def global_map(self) -> np.ndarray:
        view = self._global.view()
        view.setflags(write=False)
        return view

    def cells(self) -> np.ndarray:
        """int64 (n, 2): the (row, col) cell each robot stands on."""
        return dyn.robot_cells(self._path, self._path_len, self._path_idx, self._seg_prog, self.w)

    def positions(self) -> np.ndarray:
        """float64 (n, 2): each robot's exact (row, col) along its path, in cells."""
        out = np.empty((self.n, 2))
        for i in range(self.n):
            k = self._path_idx[i]
            a = self._path[i, k]
            pa = np.array([a // self.w, a % self.w], dtype=float)
            if k + 1 < self._path_len[i] and self._seg_prog[i] > 0:
                b = self._path[i, k + 1]
                pb = np.array([b // self.w, b % self.w], dtype=float)
                out[i] = pa + (pb - pa) * self._seg_prog[i] / np.linalg.norm(pb - pa)
            else:
                out[i] = pa
        return out

    def remaining_path(self) -> np.ndarray:
        """float64 (n,): path length (cells) each robot still has to travel to its goal; 0 if none."""
        out = np.zeros(self.n)
        for i in range(self.n):
            k, end = self._path_idx[i], self._path_len[i]
            if self._goal[i] < 0 or k + 1 >= end:
                continue
            p = self._path[i, k:end]
            steps = np.hypot(np.diff(p // self.w), np.diff(p % self.w))
            out[i] = max(0.0, float(steps.sum()) - float(self._seg_prog[i]))
        return out

    def goals(self) -> np.ndarray:
        """int64 (n, 2): each robot's current goal cell, (-1, -1) for none."""
        g = self._goal
        return np.where(g[:, None] >= 0, np.stack([g // self.w, g % self.w], axis=1), -1)

    def teammates(self, robot: int) -> dict[str, np.ndarray]:
        """What `robot` last heard from each teammate (itself included, heard now).

        cell / goal: (n, 2) (row, col), -1 where never heard or no goal; age_s: (n,) seconds
        since it heard them, inf where never.
        """
        cell, goal, age = dyn.heard_from(self._heard_cell, self._heard_goal, self._heard_tick, robot,
                                         self._tick, self.config.dt_s, self.w)
        return {HEARD_CELL: cell, HEARD_GOAL: goal, HEARD_AGE: age}

    def decision_age_s(self) -> np.ndarray:
        """(n,) seconds since each robot last chose a goal (since the start before its first)."""
        return (self._tick - self._decided_tick) * self.config.dt_s

    def trajectory(self, robot: int) -> np.ndarray:
        """(ticks + 1, 2) cells the robot stood on at every tick so far."""
        t = self._trail[robot, : self._tick + 1]
        return np.stack([t // self.w, t % self.w], axis=1)

    def path(self, robot: int) -> np.ndarray:
        """(k, 2) cells of the robot's current path, from the cell it is leaving."""
        p = self._path[robot, self._path_idx[robot] : self._path_len[robot]]
        return np.stack([p // self.w, p % self.w], axis=1)


    # --------------------------------------------------------------- metrics
    def coverage(self) -> float:
        known_free = (self._global == FREE) & self._reachable
        return float(known_free.sum()) / self._n_reachable

    def running_metrics(self) -> dict[str, float]:
        """The cheap scalar metrics so far: time_s, distance_m, decisions, coverage."""
        return {"time_s": self.time_s, "distance_m": float(self._distance.sum() * self.grid.resolution),
                "decisions": self._decisions, "coverage": self._progress[self._tick] / self._n_reachable}

    def metrics(self) -> EpisodeMetrics:
        cfg = self.config
        res = self.grid.resolution
        own = [float(((self._own[i] != 0) & (self._truth == 0) & self._reachable).sum()) / self._n_reachable
               for i in range(self.n)]
        t = np.arange(self._tick + 1) * cfg.dt_s
        return EpisodeMetrics(
            time_s=self._tick * cfg.dt_s,
            distance_m=float(self._distance.sum() * res),
            robot_distance_m=tuple(float(d * res) for d in self._distance),
            coverage=self.coverage(),
            decisions=self._decisions,
            overlap=sum(own) - 1.0,
            completed=self._terminated and not self._exhausted,
            exhausted=self._exhausted,
            truncated=self._truncated,
            progress_t=t,
            progress_coverage=self._progress[: self._tick + 1] / self._n_reachable,
        )
