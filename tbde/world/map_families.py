"""Families of generated maps, one registry (`FAMILIES`) for training on a mixture and holding families out.

Each family is ``f(seed, size) -> GridMap``: a ``size`` x ``size`` map of 0.1 m cells closed by an outer wall,
the same map for the same arguments (numpy's seeded generator and integer drawing only).

- ``random``: the paper's generator (`random_map`, section 5.1), exactly as the trainer always drew it;
- ``office``: rooms on both sides of one or two corridors, a door into each (`floor_plans.office_plan`);
- ``corridors``: a perfect maze of 1.2 m corridors over 2.4 m cells (`floor_plans.corridor_plan`);
- ``maze``: a denser maze, 0.8 m passages between 0.4 m walls on a 1.2 m pitch, with a few loops;
- ``clutter``: the paper's generator with 3x the obstacles, half their size (`bench/make_map_sets.py`'s);
- ``dungeon``: DungeonMaps-style floors, rectangular rooms of varied sizes joined by 1-2 m corridors.

Every map is usable by a team of `TEAM` robots: `usable_region` (the largest 4-connected region where a
robot of the default radius fits, as `ExplorationWorld` places the team) must hold `TEAM` cells, and for
every family but ``random`` also `MIN_SHARE` of the free cells (one connected floor, not pockets). A map
that fails is drawn again from the seeds `attempt_seed(seed, 1)`, `attempt_seed(seed, 2)`... (its name
says which try it is), so the result stays a function of the seed. ``random`` is checked only for the
team's room, which its maps at 222 cells always leave on the first try: it keeps today's maps bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from tbde.world.cells import FREE, OBSTACLE
from tbde.world.config import WorldConfig
from tbde.world.floor_plans import CORRIDOR_MIN_SIZE, OFFICE_MIN_SIZE, carve_maze, corridor_plan, office_plan
from tbde.world.maps import GridMap, MapError, _is_int, default_n_obstacles, random_map
from tbde.world.shortest_paths import disk_kernel, traversable_mask

__all__ = ["FAMILIES", "MIN_SIZE", "attempt_seed", "check_family", "clutter_map", "dungeon_plan",
           "family_map", "maze_plan", "usable_region"]

RESOLUTION = 0.1
#: the team every generated map must hold (the largest team the experiments run)
TEAM = 4
#: share of the free cells the largest region a robot fits in must hold (all families but random)
MIN_SHARE = 0.5
#: draws of one seed before giving up (a family at its smallest size fails a few in a hundred)
MAX_ATTEMPTS = 50
DUNGEON_MIN_SIZE = 48
MAZE_MIN_SIZE = 28


# ------------------------------------------------------------------------------------------- the plans
def clutter_map(seed: int, size: int = 222) -> GridMap:
    """The paper's generator with 3x its obstacles (30 at 222 cells), circles of radius 0.3-0.7 m and squares
    of side 0.5-1.5 m (half the paper's); bench/make_map_sets.py's clutter maps at 222 cells."""
    grid = random_map(seed, size=size, resolution=RESOLUTION, n_obstacles=3 * default_n_obstacles(size),
                      circle_radius=(3, 7), square_side=(5, 15))
    return GridMap(grid.occupied, RESOLUTION, name=f"clutter-{size}-seed{seed}")


def maze_plan(rng: np.random.Generator, size: int, passage: int = 8, wall: int = 4,
              loops: float = 0.1) -> np.ndarray:
    """A maze of ``passage``-cell corridors between ``wall``-cell walls: a random spanning tree (depth first,
    `carve_maze`, as `corridor_plan`) over (size - wall) // (passage + wall) cells a side, centred, then each
    wall left between two neighbouring cells opened with probability ``loops`` (a few cycles, as real floors
    have)."""
    pitch = passage + wall
    n = (size - wall) // pitch
    if n < 2:
        raise MapError(f"map family 'maze' needs size >= {2 * pitch + wall} cells, got {size}")
    o = (size - (n * pitch + wall)) // 2 + wall  # the first passage's first row / column
    occ = np.ones((size, size), dtype=bool)

    def open_between(r, c, r2, c2):
        occ[o + min(r, r2) * pitch:o + max(r, r2) * pitch + passage,
            o + min(c, c2) * pitch:o + max(c, c2) * pitch + passage] = False

    carve_maze(rng, n, open_between)
    extra = rng.random((n, n, 2)) < loops  # [.., 0]: to the right neighbour, [.., 1]: to the one below
    for r, c in zip(*np.nonzero(extra[:, :-1, 0]), strict=True):
        open_between(r, c, r, c + 1)  # (an opening the tree made already stays as it was)
    for r, c in zip(*np.nonzero(extra[:-1, :, 1]), strict=True):
        open_between(r, c, r + 1, c)
    return _walls(occ)


def dungeon_plan(rng: np.random.Generator, size: int) -> np.ndarray:
    """A DungeonMaps-style floor: rectangular rooms of varied sizes (2-6 m a side at 222 cells; 1.2 m up on
    small maps), at least 1.2 m of wall apart, joined by L-shaped corridors 1-2 m wide along a minimum
    spanning tree of the room centres, plus a corridor to the second-nearest room for about a third of the
    rooms (loops). Everything else is wall. Connected by construction."""
    if size < DUNGEON_MIN_SIZE:
        raise MapError(f"map family 'dungeon' needs size >= {DUNGEON_MIN_SIZE} cells, got {size}")
    lo = max(12, min(20, size // 5))
    hi = max(lo + 1, min(60, (size - 2) // 3))
    gap = 12
    rooms: list[tuple[int, int, int, int]] = []  # (row, col, height, width)
    want = max(3, round(12 * (size / 222) ** 2))
    for _ in range(40 * want):
        if len(rooms) == want:
            break
        h, w = (int(v) for v in rng.integers(lo, hi + 1, 2))
        if h > size - 4 or w > size - 4:
            continue
        r, c = int(rng.integers(2, size - 1 - h)), int(rng.integers(2, size - 1 - w))
        if all(r + h + gap <= r2 or r2 + h2 + gap <= r or c + w + gap <= c2 or c2 + w2 + gap <= c
               for r2, c2, h2, w2 in rooms):
            rooms.append((r, c, h, w))
    occ = np.ones((size, size), dtype=bool)
    for r, c, h, w in rooms:
        occ[r:r + h, c:c + w] = False
    if len(rooms) < 2:
        return _walls(occ)  # one room: too little floor, refused by usable_region and drawn again
    centres = np.array([(r + h // 2, c + w // 2) for r, c, h, w in rooms])
    dist = np.linalg.norm(centres[:, None, :] - centres[None, :, :], axis=2)
    for a, b in sorted(_spanning_tree(dist) | _loops(rng, dist)):
        _corridor(occ, centres[a], centres[b], int(rng.integers(10, 21)), bool(rng.random() < 0.5))
    return _walls(occ)


def _spanning_tree(dist: np.ndarray) -> set[tuple[int, int]]:
    """Prim's minimum spanning tree over a distance matrix, as (low, high) index pairs."""
    n = len(dist)
    inside, edges = {0}, set()
    while len(inside) < n:
        a, b = min(((i, j) for i in sorted(inside) for j in range(n) if j not in inside),
                   key=lambda e: dist[e])
        edges.add((min(a, b), max(a, b)))
        inside.add(b)
    return edges


def _loops(rng: np.random.Generator, dist: np.ndarray) -> set[tuple[int, int]]:
    """An edge from about a third of the rooms (3 rooms or more) to their second-nearest room."""
    if len(dist) < 3:
        return set()
    second = np.argsort(dist, axis=1, kind="stable")[:, 2]
    pick = rng.random(len(dist)) < 1 / 3
    return {(min(a, int(b)), max(a, int(b))) for a, b in enumerate(second) if pick[a]}


def _corridor(occ: np.ndarray, a: np.ndarray, b: np.ndarray, width: int, rows_first: bool) -> None:
    """Carve an L-shaped corridor of ``width`` cells from centre ``a`` to centre ``b`` (inside the wall)."""
    size = occ.shape[0]
    (ra, ca), (rb, cb) = (int(v) for v in a), (int(v) for v in b)
    corner = (rb, ca) if rows_first else (ra, cb)
    for (r0, c0), (r1, c1) in ((a, corner), (corner, b)):
        r0, c0, r1, c1 = int(r0), int(c0), int(r1), int(c1)
        top, left = min(r0, r1) - width // 2, min(c0, c1) - width // 2
        bottom, right = max(r0, r1) - width // 2 + width, max(c0, c1) - width // 2 + width
        occ[max(1, top):min(size - 1, bottom), max(1, left):min(size - 1, right)] = False


def _walls(occ: np.ndarray) -> np.ndarray:
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


# ------------------------------------------------------------------------------------------ the registry
@dataclass(frozen=True)
class Family:
    """One family: ``draw(seed, size)`` -> occupancy or GridMap, the smallest side it is drawn on, and the
    share of the free cells its robots' largest region must hold (0: only the team's room)."""

    draw: Callable[[int, int], np.ndarray | GridMap]
    min_size: int
    min_share: float = MIN_SHARE


def _from_rng(plan: Callable[[np.random.Generator, int], np.ndarray]) -> Callable[[int, int], np.ndarray]:
    return lambda seed, size: plan(np.random.default_rng(seed), size)


_SPECS: dict[str, Family] = {
    "random": Family(lambda seed, size: random_map(seed, size=size, resolution=RESOLUTION), 16, 0.0),
    "office": Family(_from_rng(office_plan), OFFICE_MIN_SIZE),
    "corridors": Family(_from_rng(corridor_plan), CORRIDOR_MIN_SIZE),
    "maze": Family(_from_rng(maze_plan), MAZE_MIN_SIZE),
    "clutter": Family(clutter_map, 32),
    "dungeon": Family(_from_rng(dungeon_plan), DUNGEON_MIN_SIZE),
}
#: the smallest map side (cells) of each family
MIN_SIZE = {name: spec.min_size for name, spec in _SPECS.items()}


def check_family(name: str, size: int) -> None:
    """MapError unless ``name`` is a family and ``size`` a side it is drawn on, naming what is allowed."""
    if name not in _SPECS:
        raise MapError(f"unknown map family {name!r}; allowed: {sorted(_SPECS)}")
    if not _is_int(size) or size < _SPECS[name].min_size:
        raise MapError(f"map family {name!r} needs size >= {_SPECS[name].min_size} cells (0.1 m each), "
                       f"got {size!r}")


def attempt_seed(seed: int, attempt: int) -> int:
    """The seed of a family's ``attempt``-th draw of ``seed``: the seed itself first, then numpy's
    SeedSequence of (seed, attempt), which no other seed's draws share."""
    if attempt == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(attempt)]).generate_state(1, np.uint64)[0]) >> 1


def usable_region(grid: GridMap, robot_radius_m: float | None = None) -> tuple[int, float]:
    """(cells, share of the free cells) of the largest 4-connected region where a robot fits (radius
    ``robot_radius_m``, by default WorldConfig's), the region `ExplorationWorld` starts a team in."""
    radius = WorldConfig().robot_radius_m if robot_radius_m is None else robot_radius_m
    known = np.where(grid.occupied, OBSTACLE, FREE).astype(np.uint8)
    fits = traversable_mask(known, disk_kernel(radius / grid.resolution))
    n_labels, labels = cv2.connectedComponents(fits, connectivity=4)
    if n_labels <= 1:
        return 0, 0.0
    cells = int(np.bincount(labels.ravel())[1:].max())
    return cells, cells / grid.n_free


def family_map(name: str, seed: int, size: int) -> GridMap:
    """The map of family ``name`` for ``seed``: its first draw that `usable_region` accepts."""
    check_family(name, size)
    spec = _SPECS[name]
    for attempt in range(MAX_ATTEMPTS):
        s = attempt_seed(seed, attempt)
        try:
            drawn = spec.draw(s, size)
        except MapError:  # e.g. obstacles burying a small random map
            continue
        occupied = drawn.occupied if isinstance(drawn, GridMap) else drawn
        if occupied.all():
            continue
        # random_map's own name on the first try ("random-222-seed3")
        label = f"{name}-{size}-seed{seed}" + ("" if attempt == 0 else f"-try{attempt}")
        grid = GridMap(occupied, RESOLUTION, name=label)
        cells, share = usable_region(grid)
        if cells >= TEAM and share >= spec.min_share:
            return grid
    raise MapError(f"map family {name!r}: no usable {size} x {size} map in {MAX_ATTEMPTS} draws of seed "
                   f"{seed} (a region for {TEAM} robots holding {spec.min_share:.0%} of the free cells); "
                   "use a larger size")


def _member(name: str) -> Callable[[int, int], GridMap]:
    def make(seed: int, size: int) -> GridMap:
        return family_map(name, seed, size)

    make.__name__ = make.__qualname__ = f"{name}_family"
    make.__doc__ = f"The {name!r} map of ``seed`` on ``size`` x ``size`` cells (`family_map`)."
    return make


#: every family: ``FAMILIES[name](seed, size) -> GridMap``
FAMILIES: dict[str, Callable[[int, int], GridMap]] = {name: _member(name) for name in _SPECS}
