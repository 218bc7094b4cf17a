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

SIZE = 222


def _walls(occ: np.ndarray) -> np.ndarray:
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


def office(rng: np.random.Generator) -> np.ndarray:
    occ = np.zeros((SIZE, SIZE), dtype=bool)
    centres = sorted(int(r) for r in rng.choice(np.arange(50, 172, 10), size=int(rng.integers(1, 3)),
                                                 replace=False))
    if len(centres) == 2 and centres[1] - centres[0] < 50:
        centres = centres[:1]
    for r in centres:  # corridor walls 1.4 m apart
        occ[r - 7, :] = occ[r + 7, :] = True
    edges = [0, *[x for r in centres for x in (r - 7, r + 7)], SIZE - 1]
    for a, b in zip(edges[0::2], edges[1::2], strict=True):  # the room bands between the corridors
        xs, x = [0], 0
        while True:
            x += int(rng.integers(30, 60))
            if x >= SIZE - 25:
                break
            occ[a:b + 1, x] = True  # a wall between two rooms
            xs.append(x)
        xs.append(SIZE - 1)
        for wall in (a, b):
            if 0 < wall < SIZE - 1:  # a corridor wall: one 0.8 m door into each room
                for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
                    d = int(rng.integers(x0 + 3, x1 - 10))
                    occ[wall, d:d + 8] = False
    return _walls(occ)


def corridors(rng: np.random.Generator) -> np.ndarray:
    cell, n = 24, SIZE // 24  # 9 x 9 maze cells of 2.4 m; corridors 1.2 m wide
    occ = np.ones((SIZE, SIZE), dtype=bool)
    seen = np.zeros((n, n), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True

    def carve(r0, c0, r1, c1):
        occ[r0:r1, c0:c1] = False

    while stack:
        r, c = stack[-1]
        carve(r * cell + 6, c * cell + 6, r * cell + 18, c * cell + 18)
        nxt = [(r + dr, c + dc) for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
               if 0 <= r + dr < n and 0 <= c + dc < n and not seen[r + dr, c + dc]]
        if not nxt:
            stack.pop()
            continue
        r2, c2 = nxt[int(rng.integers(len(nxt)))]
        seen[r2, c2] = True
        carve(min(r, r2) * cell + 6, min(c, c2) * cell + 6, max(r, r2) * cell + 18, max(c, c2) * cell + 18)
        stack.append((r2, c2))
    return _walls(occ)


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
            occ = clutter(seed) if kind == "clutter" else globals()[kind](np.random.default_rng(seed))
            save_map(GridMap(occ, 0.1, name=f"{kind}-{k:02d}"), folder / f"{kind}-{k:02d}.yaml")
        print(folder)


if __name__ == "__main__":
    main()
