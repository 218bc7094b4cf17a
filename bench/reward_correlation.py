"""How well each reward measures exploration time: the correlation of the episode return with the
exploration time, under the paper's reward and under ``env.reward.kind=time``.

The same episodes are replayed under each reward (the reward never changes the dynamics), with
random frontier and nearest frontier on the small preset's world (64 x 64 maps, 3 m LiDAR):

    python bench/reward_correlation.py --maps 40
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from tbde.methods import make_method
from tbde.world import ExplorationWorld, RewardWeights, WorldConfig, random_map

REWARDS = {
    "paper": RewardWeights(),
    "time": RewardWeights(kind="time"),
    "time_shaped": RewardWeights(kind="time", shaping=20.0),
}


def episode_return(grid, reward: RewardWeights, method: str, seed: int, args) -> tuple[float, float, int]:
    cfg = WorldConfig(n_robots=args.robots, sensor_range_m=args.sensor_range, comm_range_m=5.0, reward=reward)
    world = ExplorationWorld(grid, cfg)
    m = make_method(method, **({"seed": seed} if method == "random_frontier" else {}))
    world.reset(seed=seed)
    m.reset(world.n)
    total = 0.0
    while not world.done:
        total += world.step(m.goals(world)).reward
    return total, world.metrics().time_s, world.metrics().decisions


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--maps", type=int, default=40)
    p.add_argument("--map-size", type=int, default=64)
    p.add_argument("--sensor-range", type=float, default=3.0)
    p.add_argument("--robots", type=int, default=2)
    args = p.parse_args()
    out = {"maps": args.maps, "map_size": args.map_size, "episodes_per_reward": 2 * args.maps}
    for name, reward in REWARDS.items():
        rows = [episode_return(random_map(2_000_000 + k, size=args.map_size), reward, method, k, args)
                for k in range(args.maps) for method in ("random_frontier", "nearest_frontier")]
        ret, t, dec = (np.array(c, dtype=float) for c in zip(*rows, strict=True))
        out[name] = {"corr_return_time": round(float(np.corrcoef(ret, t)[0, 1]), 3),
                     "corr_return_decisions": round(float(np.corrcoef(ret, dec)[0, 1]), 3),
                     "mean_return": round(float(ret.mean()), 2)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
