"""Frontier clusters, traversability and reachability kept up to date where the maps changed.

A decision needs, for the deciding robot's map (or the server's map when the world checks whether
the episode is over): where a robot fits, what it can reach and the frontier clusters with their
targets. Recomputing those for the whole map at every decision made a large map cost far more per
decision than a small one. Here every map has a `MapIndex` that recomputes only the tiles
(`tbde.world.tiles`) that the tick loop flagged as changed: scans, merges of teammates' maps, dead
marks. The answers are exactly those of the from-scratch functions (`traversable_mask`,
`reachable_from`, `frontier_targets`), which a `WorldIndex` reset with `reference=True` (the world's
`_reference` flag) runs instead, so tests can replay any episode both ways.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from tbde.world import tiles as tk
from tbde.world.frontiers import CANNY_HIGH, CANNY_LOW, FrontierTargets, frontier_mask, frontier_targets
from tbde.world.shortest_paths import (
    PathsFrom,
    Planner,
    disk_kernel,
    disk_offsets,
    reachable_from,
    traversable_mask,
)

TILE_SHIFT = 4  # 16 x 16 cells: small enough that a scan's new cells touch few cells beyond them
_CANNY_REACH = 2  # a Canny edge pixel depends on the 5 x 5 pixels around it


class Reach:
    """What a robot (or the team) reaches, read from a map index: valid until that index changes."""

    def __init__(self, index: MapIndex | None, roots=None, extra=None, mask: np.ndarray | None = None):
        self._index, self._roots, self._extra, self._mask = index, roots, extra, mask
        self._version = None if index is None else index.version

    def _check(self) -> MapIndex:
        if self._index.version != self._version:
            raise RuntimeError("this reachability was read off a map that has changed since")
        return self._index

    def contains(self, cells: np.ndarray) -> np.ndarray:
        """bool per flat cell: reachable."""
        if self._mask is not None:
            return self._mask.ravel()[cells]
        i = self._check()
        return tk.contains(cells, i.trav, i.loc, i.root, self._roots, self._extra)

    def mask(self) -> np.ndarray:
        """bool (H, W) over the whole map (a whole-map pass: only for callers that need it)."""
        if self._mask is None:
            i = self._check()
            self._mask = tk.reach_mask(i.trav, i.loc, i.root, self._roots, self._extra)
        return self._mask


class MapIndex:
    """The tiles of one map (`known`, with its `dead` marks), updated from the flags in `dirty`."""

    def __init__(self, known: np.ndarray, dead: np.ndarray, dirty: np.ndarray, offsets: np.ndarray,
                 pipeline: str, scratch: np.ndarray):
        h, w = known.shape
        self.known, self.dead, self.dirty, self.offsets = known, dead, dirty, offsets
        self.robust = pipeline == "robust"
        size = 1 << TILE_SHIFT
        self.ntr, self.ntc = (h - 1 >> TILE_SHIFT) + 1, (w - 1 >> TILE_SHIFT) + 1
        n_tiles = self.ntr * self.ntc
        self.maxc = (size * size + 1) // 2  # the most 4-components a tile can hold (a checkerboard)
        # An all-unknown map: nothing traversable, no frontier, no nodes.
        self.trav = np.zeros((h, w), dtype=np.uint8)
        self.front = np.zeros((h, w), dtype=np.uint8)
        self.loc = np.full((h, w), -1, dtype=np.int32)
        self.fcount = np.zeros(n_tiles, dtype=np.int64)
        self.fcells = np.empty((n_tiles, size * size), dtype=np.int64)
        self.ncomp = np.zeros(n_tiles, dtype=np.int32)
        self.east = np.empty((n_tiles, size, 2), dtype=np.int32)
        self.south = np.empty((n_tiles, size, 2), dtype=np.int32)
        self.east_n = np.zeros(n_tiles, dtype=np.int32)
        self.south_n = np.zeros(n_tiles, dtype=np.int32)
        self.parent = np.empty(n_tiles * self.maxc, dtype=np.int32)
        self.root = np.empty(n_tiles * self.maxc, dtype=np.int32)
        self._scratch = scratch
        self._roots_ok = False
        self._clusters = None
        self.version = 0

    def update(self) -> None:
        """Recompute the flagged tiles."""
        tiles = np.flatnonzero(self.dirty)
        if tiles.size == 0:
            return
        self.dirty[tiles] = 0
        self.version += 1
        relabelled = tk.update_tiles(self.known, self.dead, tiles, TILE_SHIFT, self.offsets, self.robust,
                                     self.trav, self.front, self.fcount, self.fcells, self.loc, self.ncomp,
                                     self.maxc)
        if not self.robust:
            self._canny(tiles)
        if relabelled.size:
            tk.update_links(relabelled, TILE_SHIFT, self.trav, self.loc, self.east, self.east_n, self.south,
                            self.south_n)
            self._roots_ok = False
        self._clusters = None

    def _canny(self, tiles: np.ndarray) -> None:
        """The paper's Canny frontier on the flagged tiles, one window per run of tiles in a row."""
        h, w = self.known.shape
        size, m = 1 << TILE_SHIFT, _CANNY_REACH
        rows, cols = tiles // self.ntc, tiles % self.ntc
        breaks = np.flatnonzero((np.diff(rows) != 0) | (np.diff(cols) != 1)) + 1
        for run in np.split(np.arange(tiles.size), breaks):
            r0, c0 = rows[run[0]] * size, cols[run[0]] * size
            r1, c1 = min(r0 + size, h), min((cols[run[-1]] + 1) * size, w)
            a0, b0, a1, b1 = max(r0 - m, 0), max(c0 - m, 0), min(r1 + m, h), min(c1 + m, w)
            edges = cv2.Canny(np.ascontiguousarray(self.known[a0:a1, b0:b1]), CANNY_LOW, CANNY_HIGH)
            inner = edges[r0 - a0 : r1 - a0, c0 - b0 : c1 - b0] != 0
            self.front[r0:r1, c0:c1] = inner & (self.dead[r0:r1, c0:c1] == 0)
        tk.collect_tiles(self.front, tiles, TILE_SHIFT, self.fcount, self.fcells)

    def reach(self, sources) -> Reach:
        """What a robot at each of `sources` (flat cells) reaches, as `reachable_from` defines it."""
        if not self._roots_ok:
            tk.build_roots(self.ncomp, self.maxc, self.east, self.east_n, self.south, self.south_n,
                           self.parent, self.root)
            self._roots_ok = True
        h, w = self.known.shape
        roots, extra = tk.reach_of(np.atleast_1d(np.asarray(sources, dtype=np.int64)), self.trav, self.loc,
                                   self.root, w, h)
        return Reach(self, roots, extra)

    def clusters(self):
        """(frontier cells, their labels, label count, sizes, centroids) as `frontier_targets` has them."""
        if self._clusters is None:
            cells = tk.gather(self.fcount, self.fcells)
            self._clusters = (cells, *tk.label_clusters(self.front, cells, self._scratch))
        return self._clusters

    def targets(self, reach: Reach, min_size: int, paths: PathsFrom | None = None) -> FrontierTargets:
        """`frontier_targets(known, reach, pipeline, min_size, dead, paths)`, from the tiles."""
        reach._check()
        cells, labels, n_labels, sizes, centroids = self.clusters()
        if self.robust:
            best = tk.robust_targets(cells, labels, n_labels, sizes, centroids, self.known, min_size,
                                     self.trav, self.loc, self.root, reach._roots, reach._extra)
        else:
            best = tk.nearest_free(self.known, centroids, sizes, min_size)
        best[0] = -1  # label 0 is the background
        ids = np.flatnonzero(best >= 0)
        if not self.robust:  # the paper's targets need not be reachable
            ids = ids[reach.contains(best[ids])]
        return FrontierTargets(cells=best[ids], cluster_sizes=sizes[ids], cluster_ids=ids.astype(np.int64),
                               frontier=cells, frontier_labels=labels, shape=self.known.shape, paths=paths)


class WorldIndex:
    """A `MapIndex` per robot map and one for the server's map (slot n), and the tile flags the tick
    loop writes (`dirty`, one row per slot). With `reference` every answer is computed from scratch."""

    def __init__(self, shape: tuple[int, int], n_robots: int, pipeline: str, radius_cells: float,
                 planner: Planner):
        self.shape, self.n, self.pipeline, self.planner = shape, n_robots, pipeline, planner
        self.kernel = disk_kernel(radius_cells)
        self.offsets = disk_offsets(radius_cells)
        self.tile_shift = TILE_SHIFT
        # How far a change reaches: the robot's radius (traversability), a 4-neighbour (robust
        # frontier) or Canny's 5 x 5 window (the paper's).
        self.margin = max(int(math.floor(radius_cells)), 1 if pipeline == "robust" else _CANNY_REACH)
        h, w = shape
        self.dirty = np.zeros((n_robots + 1, ((h - 1 >> TILE_SHIFT) + 1) * ((w - 1 >> TILE_SHIFT) + 1)),
                              dtype=np.uint8)
        self._scratch = np.zeros(h * w, dtype=np.int32)
        self.reference = False
        self.maps: list[np.ndarray] = []
        self.deads: list[np.ndarray] = []
        self.index: list[MapIndex] = []

    def reset(self, maps: np.ndarray, dead: np.ndarray, global_map: np.ndarray, global_dead: np.ndarray,
              reference: bool = False) -> None:
        """A new episode on fresh (all unknown) maps."""
        self.reference = reference
        self.dirty[:] = 0
        self.maps = [*maps, global_map]
        self.deads = [*dead, global_dead]
        self.index = [MapIndex(m, d, self.dirty[k], self.offsets, self.pipeline, self._scratch)
                      for k, (m, d) in enumerate(zip(self.maps, self.deads, strict=True))]

    def relink(self, maps: np.ndarray, dead: np.ndarray, global_map: np.ndarray,
               global_dead: np.ndarray) -> None:
        """Point the indexes at these maps again: a deep copy turns the views they hold into copies
        that no longer follow the copied world's maps."""
        self.maps = [*maps, global_map]
        self.deads = [*dead, global_dead]
        for k, index in enumerate(self.index):
            index.known, index.dead, index.dirty, index._scratch = (self.maps[k], self.deads[k],
                                                                    self.dirty[k], self._scratch)

    @property
    def timings(self) -> dict:
        return self.planner.timings

    def touch(self, slots, cells: np.ndarray) -> None:
        """Flag the tiles of `cells` in the maps `slots` (after their dead marks changed)."""
        cells = np.asarray(cells, dtype=np.int64)
        if cells.size == 0:
            return
        tiles = np.unique((cells // self.shape[1] >> TILE_SHIFT) * self.index[0].ntc
                          + (cells % self.shape[1] >> TILE_SHIFT))
        for k in slots:
            self.dirty[k, tiles] = 1

    def traversable(self, slot: int) -> np.ndarray:
        """uint8 (H, W): `traversable_mask` of map `slot` (a copy the caller may keep)."""
        if self.reference:
            return traversable_mask(self.maps[slot], self.kernel)
        index = self.index[slot]
        index.update()
        return index.trav.copy()

    def reach(self, slot: int, sources) -> Reach:
        if self.reference:
            trav = traversable_mask(self.maps[slot], self.kernel)
            return Reach(None, mask=reachable_from(trav, sources))
        index = self.index[slot]
        index.update()
        return index.reach(sources)

    def paths(self, robot: int, anchor: int) -> PathsFrom:
        """Shortest paths from `anchor` over robot's map, with its reachability."""
        if self.reference:
            return PathsFrom(self.planner, traversable_mask(self.maps[robot], self.kernel), anchor)
        index = self.index[robot]
        index.update()
        return PathsFrom(self.planner, index.trav.copy(), anchor, reach=index.reach(anchor))

    def targets(self, slot: int, reach: Reach, min_size: int, paths: PathsFrom | None = None
                ) -> FrontierTargets:
        if self.reference:
            mask = reach.mask() if paths is None else paths.reachable
            return frontier_targets(self.maps[slot], mask, self.pipeline, min_size, self.deads[slot], paths)
        index = self.index[slot]
        index.update()
        return index.targets(reach, min_size, paths)

    def robot_targets(self, robot: int, anchor: int, min_size: int) -> FrontierTargets:
        """The targets of a deciding robot at `anchor`, carrying its shortest paths."""
        t0 = time.perf_counter()
        if self.reference:
            paths = PathsFrom(self.planner, traversable_mask(self.maps[robot], self.kernel), anchor)
            mask = paths.reachable
            t1 = time.perf_counter()
            targets = frontier_targets(self.maps[robot], mask, self.pipeline, min_size, self.deads[robot],
                                       paths)
        else:
            index = self.index[robot]
            index.update()
            reach = index.reach(anchor)
            paths = PathsFrom(self.planner, index.trav.copy(), anchor, reach=reach)
            t1 = time.perf_counter()
            targets = index.targets(reach, min_size, paths)
        self.timings["planning"] += t1 - t0
        self.timings["frontiers"] += time.perf_counter() - t1
        return targets

    def frontier_mask(self, slot: int) -> np.ndarray:
        """uint8 (H, W): map `slot`'s frontier mask (read-only use)."""
        if self.reference:
            return frontier_mask(self.maps[slot], self.pipeline, self.deads[slot])
        index = self.index[slot]
        index.update()
        return index.front
