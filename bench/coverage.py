"""Coverage at the end of nearest-frontier episodes: the robust frontier pipeline vs the paper's.

For each pipeline, team size and communication range, N episodes on random 222x222 maps (map
and start seed --seed + i). Reports how episodes ended (completed / truncated at the time cap /
stalled) and the distribution of the explored fraction of the reachable free space. A table
goes to stderr; the last line of stdout is one JSON object.

    .venv/bin/python bench/coverage.py                       # 50 episodes x robust x 2,3,4 x 5,8 m
    .venv/bin/python bench/coverage.py --pipelines robust,paper --episodes 10 --robots 2 --comm 5
"""

import argparse
import json
import sys

import numpy as np
from tqdm import tqdm

from tbde.methods import NearestFrontier
from tbde.methods.episode import run_episode
from tbde.world.config import WorldConfig
from tbde.world.maps import random_map
from tbde.world.world import ExplorationWorld


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--pipelines", default="robust")
    p.add_argument("--robots", default="2,3,4")
    p.add_argument("--comm", default="5,8", help="comm ranges in m, inf for unlimited")
    p.add_argument("--max-time", type=float, default=300.0, help="time cap in s")
    p.add_argument("--seed", type=int, default=20_000)
    args = p.parse_args()
    combos = [(pipe, int(n), float(c)) for pipe in args.pipelines.split(",")
              for n in args.robots.split(",") for c in args.comm.split(",")]
    results = []
    bar = tqdm(total=len(combos) * args.episodes, unit="ep", file=sys.stderr)
    for pipe, n, comm in combos:
        cfg = WorldConfig(n_robots=n, comm_range_m=comm, frontier_pipeline=pipe, max_time_s=args.max_time)
        cov, ended = [], {"completed": 0, "time_cap": 0, "stalled": 0}
        for i in range(args.episodes):
            world = ExplorationWorld(random_map(args.seed + i), cfg, seed=args.seed + i)
            m = run_episode(world, NearestFrontier())
            cov.append(m.coverage)
            if m.completed:
                ended["completed"] += 1
            elif m.time_s >= args.max_time - 1e-9:
                ended["time_cap"] += 1
            else:
                ended["stalled"] += 1
            bar.set_postfix(pipeline=pipe, robots=n, comm=comm)
            bar.update()
        c = np.array(cov)
        row = {"pipeline": pipe, "robots": n, "comm_range_m": None if np.isinf(comm) else comm,
               "episodes": args.episodes, **ended, "below_99": int((c < 0.99).sum()),
               "coverage": {q: round(float(np.percentile(c, v)), 5)
                            for q, v in (("min", 0), ("p5", 5), ("median", 50), ("max", 100))}}
        results.append(row)
    bar.close()
    print(f"{'pipeline':8} {'n':>2} {'comm':>5} {'done':>5} {'cap':>4} {'stall':>5} {'<99%':>5} "
          f"{'min':>7} {'p5':>7} {'median':>7}", file=sys.stderr)
    for r in results:
        cv = r["coverage"]
        print(f"{r['pipeline']:8} {r['robots']:>2} {str(r['comm_range_m']):>5} {r['completed']:>5} "
              f"{r['time_cap']:>4} {r['stalled']:>5} {r['below_99']:>5} {cv['min']:>7.4f} {cv['p5']:>7.4f} "
              f"{cv['median']:>7.4f}", file=sys.stderr)
    print(json.dumps({"results": results, "seed": args.seed, "max_time_s": args.max_time}))


if __name__ == "__main__":
    main()
