"""Cost of the TorchRL env over the bare world: seconds per decision step, random masked policy.

The env runs episodes with `MaskedRandomPolicy`; inside that same run the time spent in
`ExplorationWorld.step` is the bare world's cost of exactly those steps, and the rest (policy,
observation building, mask update, TensorDict traffic, TorchRL's step machinery) is the env's
overhead. One core; the last stdout line is JSON.

    .venv/bin/python bench/env_overhead.py --episodes 10
"""

# ruff: noqa: E402  (the thread limits must be set before numpy, numba, torch and cv2 are imported)
import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse
import json
import time

import cv2
import torch

from tbde.envs.random_policy import MaskedRandomPolicy
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.world import ExplorationWorld, WorldConfig, random_map

cv2.setNumThreads(1)
torch.set_num_threads(1)


def run(maps, cfg, seed) -> tuple[float, float, int]:
    """(env wall s, of which inside world.step, steps) over one episode per map."""
    inside = [0.0]
    real_step = ExplorationWorld.step

    def timed_step(self, goals):
        t0 = time.perf_counter()
        try:
            return real_step(self, goals)
        finally:
            inside[0] += time.perf_counter() - t0

    env = ExplorationEnv(maps, cfg, seed=seed)
    policy = MaskedRandomPolicy(seed=seed)
    ExplorationWorld.step = timed_step
    try:
        steps, episodes = 0, 0
        t0 = time.perf_counter()
        td = env.reset()
        while episodes < len(maps):
            td = env.step(policy(td))
            steps += 1
            if td["next", "done"].item():
                episodes += 1
                td = env.reset()
            else:
                td = td["next"]
        wall = time.perf_counter() - t0
    finally:
        ExplorationWorld.step = real_step
    return wall, inside[0], steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--robots", type=int, default=2)
    p.add_argument("--size", type=int, default=222)
    p.add_argument("--seed", type=int, default=30_000)
    args = p.parse_args()
    cfg = WorldConfig(n_robots=args.robots)
    maps = [random_map(args.seed + i, size=args.size) for i in range(args.episodes)]
    run(maps[:1], cfg, args.seed)  # warm-up: numba compilation
    wall, world_s, steps = run(maps, cfg, args.seed)
    out = {"episodes": args.episodes, "robots": args.robots, "size": args.size, "steps": steps,
           "env_ms_per_step": round(1000 * wall / steps, 3),
           "world_ms_per_step": round(1000 * world_s / steps, 3),
           "overhead_ms_per_step": round(1000 * (wall - world_s) / steps, 3),
           "ratio": round(wall / world_s, 3), "target_ratio": 1.2}
    out["meets_target"] = out["ratio"] <= out["target_ratio"]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
