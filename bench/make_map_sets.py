"""Map sets unlike the training maps, for the generalisation test (``tbde-eval maps=<folder>``).

    python bench/make_map_sets.py --out runs/maps --count 10     # runs/maps/{office,corridors,clutter}/

- office: a floor of rooms on both sides of one or two corridors, a door into each room;
- corridors: a maze of 1.2 m corridors (a random spanning tree over a coarse grid);
- clutter: the paper's generator with 3x the obstacles, half their size.
All 222 x 222 cells at 0.1 m (22.2 m), saved as ROS map_server YAML + PNG.
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

from tbde.world import GridMap, random_map, save_map
from tbde.world.floor_plans import SIZE, corridor_plan, office_plan


def clutter(seed: int) -> np.ndarray:
    return random_map(seed, size=SIZE, n_obstacles=30, circle_radius=(3, 7), square_side=(5, 15)).occupied


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/maps")
    p.add_argument("--count", type=int, default=10)
    p.add_argument("--seed", type=int, default=3_000_000)
    args = p.parse_args()
    for kind in ("office", "corridors", "clutter"):
        folder = pathlib.Path(args.out) / kind
        folder.mkdir(parents=True, exist_ok=True)
        for k in range(args.count):
            seed = args.seed + k
            plan = {"office": office_plan, "corridors": corridor_plan}.get(kind)
            occ = clutter(seed) if plan is None else plan(np.random.default_rng(seed))
            save_map(GridMap(occ, 0.1, name=f"{kind}-{k:02d}"), folder / f"{kind}-{k:02d}.yaml")
        print(folder)


if __name__ == "__main__":
    main()
