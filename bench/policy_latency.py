"""Decision latency of the learned method at the paper's size: one robot's decision (its candidate
tokens + one actor forward), one thread, 222 x 222 map, 12 m LiDAR.

    python bench/policy_latency.py                      # the shipped checkpoint
    python bench/policy_latency.py --checkpoint runs/train/<run>/checkpoints/last.pt
    python bench/policy_latency.py --method dme_drl     # DME-DRL (its sectors + CNN + LSTM)
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from tbde.methods import NearestFrontier, make_method
from tbde.world import ExplorationWorld, WorldConfig, random_map


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--method", default="tbde_net", choices=["tbde_net", "dme_drl"])
    p.add_argument("--robots", type=int, default=2)
    p.add_argument("--decisions", type=int, default=60)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    method = make_method(args.method, checkpoint=args.checkpoint)
    world = ExplorationWorld(random_map(2_000_000), WorldConfig(n_robots=args.robots), seed=0)
    world.reset()
    method.reset(world.n)
    nf = NearestFrontier()
    nf.reset(world.n)
    times = []
    while len(times) < args.decisions and not world.done:
        t0 = time.perf_counter()
        goals = method.goals(world)
        times.append((time.perf_counter() - t0) / max(1, len(goals)))
        world.step(nf.goals(world))  # move on with nearest frontier: the timing is the policy's alone
    ms = np.array(times[3:]) * 1000  # the first calls compile numba kernels
    print(json.dumps({"method": args.method, "map": 222, "robots": args.robots, "threads": args.threads,
                      "decisions": len(ms),
                      "ms_per_robot_decision_median": round(float(np.median(ms)), 2),
                      "ms_p90": round(float(np.percentile(ms, 90)), 2)}))


if __name__ == "__main__":
    main()
