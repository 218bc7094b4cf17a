"""The Table 3 protocol: every method on the same maps and starts, in MuJoCo and in the grid world.

For each (team size, map, run) the start cells come from the grid world's start rule with the sweep's seed,
so every method and both engines start from the same places (a paired comparison). Each task runs one
physics episode and the grid-world episode of the same method from the same starts; each finished task
appends its two rows to results.csv at once, so an interrupted sweep continues where it stopped; at the end
results.csv is rewritten in the sweep's task order. sim.json records the settings and the contents of the
maps and checkpoints, as tbde-eval's sweep.json does: both run behind tbde.evaluation.resumable.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field

from tbde.config import RayConfig
from tbde.evaluation.resumable import Ledger, run_resumable
from tbde.evaluation.store import Columns, SweepError
from tbde.evaluation.sweep import MapSource, start_seed
from tbde.methods import make_method
from tbde.methods.episode import run_episode
from tbde.physics.deploy import physics_planner
from tbde.physics.harness import PhysicsEpisode
from tbde.physics.metrics import OUTCOMES
from tbde.physics.sim_config import SimConfig
from tbde.world.config import WorldConfig
from tbde.world.world import ExplorationWorld

ENGINES = ("physics", "grid")
COLUMNS = Columns([
    "method",
    "team_size",
    "map_id",
    "run",
    "seed",
    "engine",
    "outcome",
    "time_s",
    "distance_m",
    "coverage",
    "map_agreement",
    "wall_collisions",
    "robot_collisions",
    "stuck_events",
    "decisions",
    "wall_s",
], {**dict.fromkeys(("team_size", "run", "seed", "wall_collisions", "robot_collisions", "stuck_events",
                     "decisions"), int),
    **dict.fromkeys(("time_s", "distance_m", "coverage", "map_agreement", "wall_s"), float),
    "engine": ENGINES, "outcome": OUTCOMES})


@dataclass(frozen=True)
class SimTask:
    method: str
    team_size: int
    map_id: str
    run: int

    @property
    def key(self) -> tuple:
        return (self.method, self.team_size, self.map_id, self.run)


@dataclass(frozen=True)
class SimSweep:
    methods: tuple[str, ...]
    team_sizes: tuple[int, ...]
    maps: MapSource
    runs: int
    sim: SimConfig = field(default_factory=SimConfig)
    method_params: dict = field(default_factory=dict)
    start_seed_base: int = 0
    start_spread_m: float | None = 10.0

    def __post_init__(self):
        for name in ("methods", "team_sizes"):
            if not getattr(self, name):
                raise SweepError(f"{name} is empty: nothing to run")
        if self.runs < 1:
            raise SweepError(f"runs must be >= 1, got {self.runs}")

    def world_config(self, team_size: int) -> WorldConfig:
        """The grid world that pairs with the physics: its planning radius, sensor range and comm range."""
        phys = self.sim.physics
        return WorldConfig(
            n_robots=team_size,
            sensor_range_m=phys.lidar.range_m,
            comm_range_m=self.sim.comm_range_m,
            speed_mps=phys.robot.max_speed_mps,
            robot_radius_m=self.sim.planning_radius_m,
            start_spread_m=self.start_spread_m,
            completion_coverage=self.sim.completion_coverage,
        )

    def tasks(self) -> list[SimTask]:
        return [
            SimTask(m, n, map_id, r)
            for n in self.team_sizes
            for map_id in self.maps.ids
            for r in range(self.runs)
            for m in self.methods
        ]

    def identity(self) -> dict:
        """What must match for a results folder to be resumed."""
        return json.loads(
            json.dumps(
                {
                    "maps": {"kind": self.maps.kind, "folder": self.maps.folder},
                    "sim": asdict(self.sim),
                    "start_seed_base": self.start_seed_base,
                    "start_spread_m": self.start_spread_m,
                    "method_params": self.method_params,
                },
                default=str,
            )
        )

    def check(self) -> None:
        """Every failure we can foresee, before any episode: unknown methods, a team that does not fit."""
        for name in self.methods:
            method = make_method(name, **self.method_params.get(name, {}))
            for n in self.team_sizes:
                for map_id in self.maps.ids:
                    try:
                        method.check_task(n, self.maps.load(map_id).shape)
                    except ValueError as err:
                        raise SweepError(f"method {name!r}, team size {n}, map {map_id}: {err}") from err
        for map_id in self.maps.ids:
            grid = self.maps.load(map_id)
            try:
                world = ExplorationWorld(grid, self.world_config(max(self.team_sizes)), seed=0)
                world.reset()
                PhysicsEpisode(
                    grid, physics_planner("nearest_frontier", world.n, self.sim), self.sim, world.cells()
                )
            except ValueError as err:
                raise SweepError(f"map {map_id}: {err}") from err

    def starts(self, task: SimTask):
        """(seed, start cells) of a task: the grid world's start rule, the same for every method."""
        map_index = self.maps.ids.index(task.map_id)
        seed = start_seed(map_index, task.run, task.team_size, self.start_seed_base)
        world = ExplorationWorld(self.maps.load(task.map_id), self.world_config(task.team_size), seed=seed)
        world.reset()
        return seed, world.cells()

    def physics_episode(self, task: SimTask, starts=None) -> PhysicsEpisode:
        """The task's physics episode, not yet run; ``starts``: its ``(seed, cells)`` if already drawn."""
        seed, starts = self.starts(task) if starts is None else starts
        planner = physics_planner(
            task.method.split(":", 1)[0], task.team_size, self.sim, self.method_params.get(task.method)
        )
        return PhysicsEpisode(self.maps.load(task.map_id), planner, self.sim, starts, seed=seed)


def run_sim_task(sweep: SimSweep, task: SimTask) -> list[dict]:
    """The physics row and the grid-world row of one task."""
    seed, starts = sweep.starts(task)
    episode = sweep.physics_episode(task, (seed, starts))
    m = episode.run()
    base = {
        "method": task.method,
        "team_size": task.team_size,
        "map_id": task.map_id,
        "run": task.run,
        "seed": seed,
    }
    physics = {**base, "engine": "physics", **{k: v for k, v in m.summary().items() if k in COLUMNS}}
    world = ExplorationWorld(sweep.maps.load(task.map_id), sweep.world_config(task.team_size), seed=seed)
    method = make_method(task.method.split(":", 1)[0], **sweep.method_params.get(task.method, {}))
    t0 = time.perf_counter()
    g = run_episode(world, method, starts=starts)
    grid = {
        **base,
        "engine": "grid",
        "outcome": g.outcome,
        "time_s": round(g.time_s, 3),
        "distance_m": round(g.distance_m, 3),
        "coverage": round(g.coverage, 5),
        "map_agreement": 1.0,
        "wall_collisions": 0,
        "robot_collisions": 0,
        "stuck_events": 0,
        "decisions": g.decisions,
        "wall_s": round(time.perf_counter() - t0, 3),
    }
    return [physics, grid]


def _key(row: dict) -> tuple:
    return (row["method"], int(row["team_size"]), row["map_id"], int(row["run"]))


class SimLedger(Ledger):
    """tbde-sim's folder: results.csv (a physics and a grid-world row per task), sim.json."""

    command = "tbde-sim"
    settings = "sim.json"
    what = "a tbde-sim sweep"
    files = (("results.csv", COLUMNS),)

    def key(self, row: dict) -> tuple:
        return _key(row)

    def finished(self, rows: list[dict]) -> tuple[list[dict], list[dict]]:
        # A task counts as done only with both rows; a half-written task (killed between rows) runs again.
        engines: dict[tuple, set] = {}
        for r in rows:
            engines.setdefault(_key(r), set()).add(r["engine"])
        done = {k for k, e in engines.items() if e == set(ENGINES)}
        return rows, [r for r in rows if _key(r) in done]

    def postfix(self, pair: list[dict]) -> dict:
        p = pair[0]
        sim_x = p["time_s"] / max(p["wall_s"], 1e-9)
        return {"method": p["method"], "n": p["team_size"], "sim_x": f"{sim_x:.0f}"}

    def place(self, row: dict, order: dict[tuple, int]) -> tuple:
        """In the sweep's task order, physics then grid; rows of a larger earlier sweep stay, after these."""
        i = order.get(_key(row))
        return (len(order), 0) if i is None else (i, ENGINES.index(row["engine"]))


def run_sim_sweep(sweep: SimSweep, out, workers: int = 1, progress: bool = True, launcher: str = "local",
                  ray: RayConfig | None = None) -> list[dict]:
    """Run every task not yet in ``out``/results.csv (one sweep per folder at a time); returns every row.
    ``launcher``/``ray``: where the tasks run, as in tbde-eval (tbde.evaluation.resumable)."""
    return run_resumable(SimLedger(), sweep, out, run_sim_task, workers, progress, launcher, ray)
