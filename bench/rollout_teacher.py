"""The warm start's look-ahead teacher against its base method: how much foresight on the ground truth gives.

For each team size, map seed `--seed` + i and start seed i, the base method and the rollout teacher
(`tbde.training.rollout_teacher.RolloutTeacher`, `--width` targets per decision) each run one episode on
the same map and starts. Prints one JSON line per episode and then, per team size, the ratio of mean
times (teacher / base) with a paired bootstrap 95 % interval and the teacher's wall seconds per episode
(the warm start's cost per labelled episode).

    .venv/bin/python bench/rollout_teacher.py                       # NBV, teams 2-4, 8 paper maps, 5 m
    .venv/bin/python bench/rollout_teacher.py --size 64 --sensor 3 --base assignment --maps 12
"""

# ruff: noqa: E402  (the thread limits must be set before numpy, numba and cv2 are imported)
import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse
import json
import time

import numpy as np

from tbde.methods import make_method
from tbde.methods.episode import run_episode
from tbde.training.rollout_teacher import RolloutTeacher
from tbde.world import ExplorationWorld, WorldConfig, random_map


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--base", default="next_best_view")
    p.add_argument("--width", type=int, default=4)
    p.add_argument("--margin", type=float, default=0.0, help="trainer.warm_start.rollout_margin")
    p.add_argument("--teams", type=int, nargs="+", default=[2, 3, 4])
    p.add_argument("--maps", type=int, default=8)
    p.add_argument("--seed", type=int, default=2_000_000)
    p.add_argument("--size", type=int, default=222)
    p.add_argument("--sensor", type=float, default=12.0, help="LiDAR range, m")
    p.add_argument("--comm", type=float, default=5.0, help="communication range, m")
    p.add_argument("--boot", type=int, default=4000)
    args = p.parse_args()
    rng = np.random.default_rng(0)
    for n in args.teams:
        config = WorldConfig(n_robots=n, sensor_range_m=args.sensor, comm_range_m=args.comm)
        base, ahead, wall = [], [], []
        for i in range(args.maps):
            grid = random_map(args.seed + i, size=args.size)
            b = run_episode(ExplorationWorld(grid, config), make_method(args.base), seed=i)
            t0 = time.perf_counter()
            teacher = RolloutTeacher(make_method(args.base), args.width, args.margin)
            a = run_episode(ExplorationWorld(grid, config), teacher, seed=i)
            wall.append(time.perf_counter() - t0)
            base.append(b.time_s)
            ahead.append(a.time_s)
            print(json.dumps({"team": n, "map": args.seed + i, "base_s": b.time_s, "teacher_s": a.time_s,
                              "teacher_completed": a.outcome == "completed", "rollouts": teacher.rollouts,
                              "teacher_wall_s": round(wall[-1], 2)}), flush=True)
        x, y = np.array(ahead), np.array(base)
        idx = rng.integers(len(x), size=(args.boot, len(x)))
        boot = x[idx].sum(1) / y[idx].sum(1)
        print(json.dumps({"team": n, "base": args.base, "width": args.width, "margin": args.margin,
                          "maps": len(x),
                          "base_mean_s": round(float(y.mean()), 3),
                          "teacher_mean_s": round(float(x.mean()), 3),
                          "ratio_of_means": round(float(x.sum() / y.sum()), 4),
                          "ci95": [round(float(v), 4) for v in np.percentile(boot, [2.5, 97.5])],
                          "teacher_wall_s_per_episode": round(float(np.mean(wall)), 2)}), flush=True)


if __name__ == "__main__":
    main()
