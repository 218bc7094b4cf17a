"""Generated floor plans unlike the paper's random obstacles: offices (rooms off corridors), corridor mazes.

Used for the generalisation tests (``tbde-sim maps=office``, ``bench/make_map_sets.py``) and as training map
families (`tbde.world.map_families`). Both are 222 x 222 cells at 0.1 m (22.2 m, the paper's test area) by
default, ``size`` x ``size`` cells when asked (the corridors, doors and rooms keep their size in metres),
closed by an outer wall. At 222 cells ``size`` changes nothing: the same rng gives the same plan as before.
"""

from __future__ import annotations

import numpy as np

from tbde.world.maps import GridMap

SIZE = 222
#: the smallest ``size`` each plan is drawn on: two rows to put a corridor on; a maze of 2 x 2 cells
OFFICE_MIN_SIZE = 51
CORRIDOR_MIN_SIZE = 48


def _walls(occ: np.ndarray) -> np.ndarray:
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


def _check_size(size: int, least: int, plan: str) -> None:
    if not isinstance(size, (int, np.integer)) or isinstance(size, bool) or size < least:
        raise ValueError(f"{plan} needs size >= {least} cells, got {size!r}")


def office_plan(rng: np.random.Generator, size: int = SIZE) -> np.ndarray:
    """Rooms on both sides of one or two corridors (walls 1.4 m apart), a 0.8 m door into each room.
    A corridor's centre row is min(5 m, max(2 m, a quarter of the side)) or more from the map's edges."""
    _check_size(size, OFFICE_MIN_SIZE, "office_plan")
    margin = min(50, max(20, size // 4))
    occ = np.zeros((size, size), dtype=bool)
    centres = sorted(int(r) for r in rng.choice(np.arange(margin, size - margin, 10),
                                                 size=int(rng.integers(1, 3)), replace=False))
    if len(centres) == 2 and centres[1] - centres[0] < 50:
        centres = centres[:1]
    for r in centres:  # corridor walls 1.4 m apart
        occ[r - 7, :] = occ[r + 7, :] = True
    edges = [0, *[x for r in centres for x in (r - 7, r + 7)], size - 1]
    for a, b in zip(edges[0::2], edges[1::2], strict=True):  # the room bands between the corridors
        xs, x = [0], 0
        while True:
            x += int(rng.integers(30, 60))
            if x >= size - 25:
                break
            occ[a:b + 1, x] = True  # a wall between two rooms
            xs.append(x)
        xs.append(size - 1)
        for wall in (a, b):
            if 0 < wall < size - 1:  # a corridor wall: one 0.8 m door into each room
                for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
                    d = int(rng.integers(x0 + 3, x1 - 10))
                    occ[wall, d:d + 8] = False
    return _walls(occ)


def carve_maze(rng: np.random.Generator, n: int, open_between) -> None:
    """A random spanning tree over n x n maze cells, depth first from (0, 0): ``open_between(r, c, r2, c2)``
    opens cell (r, c) alone (r2, c2 = r, c) or the passage from it to its neighbour (r2, c2)."""
    seen = np.zeros((n, n), dtype=bool)
    seen[0, 0] = True
    stack = [(0, 0)]
    while stack:
        r, c = stack[-1]
        open_between(r, c, r, c)
        nxt = [(r + dr, c + dc) for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
               if 0 <= r + dr < n and 0 <= c + dc < n and not seen[r + dr, c + dc]]
        if not nxt:
            stack.pop()
            continue
        r2, c2 = nxt[int(rng.integers(len(nxt)))]
        seen[r2, c2] = True
        open_between(r, c, r2, c2)
        stack.append((r2, c2))


def corridor_plan(rng: np.random.Generator, size: int = SIZE) -> np.ndarray:
    """A maze of 1.2 m corridors: a random spanning tree over 9 x 9 cells of 2.4 m (size // 24 a side)."""
    _check_size(size, CORRIDOR_MIN_SIZE, "corridor_plan")
    cell, n = 24, size // 24  # 9 x 9 maze cells of 2.4 m at 222 cells; corridors 1.2 m wide
    occ = np.ones((size, size), dtype=bool)

    def open_between(r, c, r2, c2):
        occ[min(r, r2) * cell + 6:max(r, r2) * cell + 18,
            min(c, c2) * cell + 6:max(c, c2) * cell + 18] = False

    carve_maze(rng, n, open_between)
    return _walls(occ)


def office_map(seed: int) -> GridMap:
    """The office floor plan of ``seed`` as a map (0.1 m cells)."""
    return GridMap(office_plan(np.random.default_rng(seed)), 0.1, name=f"office-{seed}")
