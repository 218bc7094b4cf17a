"""Speed of the physics harness (issue 13): simulated seconds per wall second, 4 robots, LiDAR + mapping +
control + the planner, on one core. Prints JSON.

    OMP_NUM_THREADS=1 python bench/physics_speed.py --episodes 6 --robots 4
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from tbde.physics.deploy import physics_planner
from tbde.physics.harness import PhysicsEpisode
from tbde.physics.sim_config import SimConfig
from tbde.world import ExplorationWorld, WorldConfig, random_map
from tbde.world.floor_plans import office_map


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=6, help="half on offices, half on the paper's random maps")
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--method", default="nearest_frontier")
    p.add_argument("--seed", type=int, default=5_000_000)
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cfg = SimConfig()
    rows = []
    for k in range(args.episodes):
        seed = args.seed + k
        grid = office_map(seed) if k % 2 == 0 else random_map(seed)
        world = ExplorationWorld(
            grid, WorldConfig(n_robots=args.robots, robot_radius_m=cfg.planning_radius_m), seed=seed
        )
        world.reset()
        episode = PhysicsEpisode(
            grid, physics_planner(args.method, args.robots, cfg), cfg, world.cells(), seed=seed
        )
        t0 = time.perf_counter()
        m = episode.run()
        wall = time.perf_counter() - t0
        rows.append(
            {
                "map": grid.name,
                "sim_s": m.time_s,
                "wall_s": round(wall, 3),
                "real_time_factor": round(m.time_s / wall, 1),
                "outcome": m.outcome,
                "coverage": round(m.coverage, 4),
                "map_agreement": round(m.map_agreement, 5),
            }
        )
    sim, wall = sum(r["sim_s"] for r in rows), sum(r["wall_s"] for r in rows)
    print(
        json.dumps(
            {
                "robots": args.robots,
                "method": args.method,
                "episodes": rows,
                "real_time_factor": round(sim / wall, 1),
                "median_real_time_factor": float(np.median([r["real_time_factor"] for r in rows])),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
