"""Exact 8-connected shortest paths on a robot's known map, compiled with numba.

Straight steps cost 1 cell, diagonal steps sqrt(2); a diagonal step is forbidden when both
cells beside it are blocked (no squeezing between two obstacles). The search is Dijkstra with a
bucket queue of width 1 (Dial's algorithm): every edge costs at least 1, so cells in the same
bucket cannot improve one another and may be settled in any order. That is exact and avoids a
heap. One search from the robot gives the distance to every candidate frontier at once.

Traversability (`traversable_mask`): known free and farther than the robot radius from every
known obstacle; unknown cells are blocked.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
from numba import njit

from tbde.world.cells import FREE, OBSTACLE

SQRT2 = math.sqrt(2.0)
# Neighbour order: 4 straight steps, then 4 diagonals.
_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


def disk_offsets(radius_cells: float) -> np.ndarray:
    """int32 (D, 2) offsets of the cells whose centres lie within `radius_cells` of the origin."""
    r = int(np.floor(radius_cells))
    dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
    inside = dr * dr + dc * dc <= radius_cells * radius_cells
    return np.stack([dr[inside], dc[inside]], axis=1).astype(np.int32)


def disk_kernel(radius_cells: float) -> np.ndarray:
    """uint8 structuring element of the same disk, for cv2.dilate."""
    r = int(np.floor(radius_cells))
    kernel = np.zeros((2 * r + 1, 2 * r + 1), dtype=np.uint8)
    off = disk_offsets(radius_cells)
    kernel[off[:, 0] + r, off[:, 1] + r] = 1
    return kernel


def traversable_mask(known: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """uint8 (H, W): 1 where a robot centre may be, given a map in the paper's encoding.

    `clearance` is `disk_kernel(robot_radius_cells)`: cells that close to a known obstacle are blocked.
    """
    obstacles = (known == OBSTACLE).view(np.uint8)
    near = cv2.dilate(obstacles, clearance) if clearance.size > 1 else obstacles
    return ((known == FREE) & (near == 0)).view(np.uint8)


# Search state flags per cell (the only array a search clears: dist and parent are valid where SEEN).
SEEN, DONE, STOP = 1, 2, 4


@njit(cache=True, nogil=True)
def shortest_paths(
    traversable: np.ndarray,  # uint8 (H, W)
    sources: np.ndarray,  # int64 (S,): flat indices; always allowed even if not traversable
    stop_cells: np.ndarray,  # int64: stop after the distance level where one of these settles
    dist: np.ndarray,  # float64 (H*W,) out: path length in cells where SEEN (exact where DONE)
    parent: np.ndarray,  # int64 (H*W,) out: previous cell on a shortest path where SEEN, -1 at sources
    buckets: np.ndarray,  # int32 (3, cap) scratch, cap >= 8 * H * W + S
    state: np.ndarray,  # uint8 (H*W,) in: zeros; out: SEEN | DONE flags
) -> bool:
    """Single- or multi-source Dijkstra; True when it settled everything reachable.

    Stopping early finishes the current level (all cells with the same floor(distance)), so
    every cell tied with the first stop cell is settled too. Only `state` must be cleared before
    a search, so a short search costs what it visits.
    """
    h, w = traversable.shape
    trav = traversable.ravel()
    for s in stop_cells:
        state[s] |= STOP
    # Each bucket is a FIFO queue (wavefront order keeps memory access local). Every push
    # strictly lowers dist[v] after a neighbour settles, so there are <= 8 per cell in all.
    tails = np.zeros(3, dtype=np.int64)
    for s in sources:
        dist[s] = 0.0
        parent[s] = -1
        state[s] |= SEEN
        buckets[0, tails[0]] = s
        tails[0] += 1
    level = 0
    empty_levels = 0
    stopping = False
    while empty_levels < 3:
        b = level % 3
        if tails[b] == 0:
            empty_levels += 1
            level += 1
            continue
        empty_levels = 0
        # Drain this bucket; pushes from it land in the next two buckets only.
        b1 = b + 1 if b < 2 else 0
        b2 = b1 + 1 if b1 < 2 else 0
        next_level = level + 2.0
        head = 0
        while head < tails[b]:
            u = buckets[b, head]
            head += 1
            su = state[u]
            du = dist[u]
            if su & DONE or int(du) != level:
                continue  # stale entry: u was improved, or settled from another copy
            state[u] = su | DONE
            stopping |= su & STOP != 0
            ur = u // w
            uc = u - ur * w
            if 0 < ur < h - 1 and 0 < uc < w - 1:  # interior: the 8 neighbours written out
                nd = du + 1.0
                nb = b1 if nd < next_level else b2
                for v in (u - w, u + w, u - 1, u + 1):
                    if trav[v] and not state[v] & DONE and (state[v] & SEEN == 0 or nd < dist[v]):
                        dist[v] = nd
                        parent[v] = u
                        state[v] |= SEEN
                        buckets[nb, tails[nb]] = v
                        tails[nb] += 1
                nd = du + SQRT2
                nb = b1 if nd < next_level else b2
                tn, ts, tw, te = trav[u - w], trav[u + w], trav[u - 1], trav[u + 1]
                # A diagonal step needs a free cell beside it (no squeezing between two obstacles).
                for v, side in ((u - w - 1, tn | tw), (u - w + 1, tn | te), (u + w - 1, ts | tw),
                                (u + w + 1, ts | te)):
                    if side and trav[v] and not state[v] & DONE and (state[v] & SEEN == 0 or nd < dist[v]):
                        dist[v] = nd
                        parent[v] = u
                        state[v] |= SEEN
                        buckets[nb, tails[nb]] = v
                        tails[nb] += 1
                continue
            for k in range(8):  # on the map's border: with bounds checks
                vr = ur + _DR[k]
                vc = uc + _DC[k]
                if vr < 0 or vc < 0 or vr >= h or vc >= w:
                    continue
                v = vr * w + vc
                if trav[v] == 0 or state[v] & DONE:
                    continue
                if k >= 4:
                    if trav[ur * w + vc] == 0 and trav[vr * w + uc] == 0:
                        continue
                    nd = du + SQRT2
                else:
                    nd = du + 1.0
                if state[v] & SEEN == 0 or nd < dist[v]:
                    dist[v] = nd
                    parent[v] = u
                    state[v] |= SEEN
                    nb = b1 if nd < next_level else b2
                    buckets[nb, tails[nb]] = v
                    tails[nb] += 1
        tails[b] = 0
        if stopping:
            return False
        level += 1
    return True


@njit(cache=True, nogil=True)
def trace_path(parent: np.ndarray, goal: int, out: np.ndarray) -> int:
    """Write the flat cells from the source to `goal` into `out`; return their count."""
    n = 0
    v = goal
    while v >= 0:
        out[n] = v
        n += 1
        v = parent[v]
    # Reverse in place: the walk above went goal -> source.
    for i in range(n // 2):
        out[i], out[n - 1 - i] = out[n - 1 - i], out[i]
    return n


def reachable_from(traversable: np.ndarray, sources) -> np.ndarray:
    """bool (H, W): the cells a search from `sources` (one flat index or several) reaches.

    With the no-squeeze rule, a diagonal step is allowed only when a cell beside it is
    traversable, so the straight path around it exists too: reachability is exactly
    4-connectivity, which OpenCV labels far faster than a search.
    """
    src = np.atleast_1d(np.asarray(sources, dtype=np.int64))
    trav = np.ascontiguousarray(traversable, dtype=np.uint8)
    if not trav.flat[src].all():
        trav = trav.copy()
        trav.flat[src] = 1  # the robots' own cells always count
    _, labels = cv2.connectedComponents(trav, connectivity=4, ltype=cv2.CV_32S)
    return np.isin(labels, labels.flat[src]) if src.size > 1 else labels == labels.flat[src[0]]


class Planner:
    """Shortest-path searches on one map size, with reusable scratch buffers."""

    def __init__(self, shape: tuple[int, int]):
        self.shape = (int(shape[0]), int(shape[1]))
        size = self.shape[0] * self.shape[1]
        self._buckets = np.empty((3, 8 * size + 8), dtype=np.int32)
        self.timings = {"planning": 0.0}  # cumulative search seconds (a world shares its own dict)

    def run(self, traversable: np.ndarray, sources, stop_cells=None) -> Search:
        """Dijkstra from `sources` (flat indices, 1 to 8) over `traversable`; with `stop_cells` it
        stops once the nearest of them (and every cell tied with it) is settled."""
        if traversable.shape != self.shape:
            raise ValueError(f"traversable has shape {traversable.shape}, planner expects {self.shape}")
        size = self.shape[0] * self.shape[1]
        if isinstance(sources, int) and 0 <= sources < size:  # the common case, checked cheaply
            src = np.array([sources], dtype=np.int64)
        else:
            src = np.atleast_1d(np.asarray(sources, dtype=np.int64))
            if src.size == 0 or src.size > 8 or src.min() < 0 or src.max() >= size:
                raise ValueError(f"sources must be 1 to 8 flat cell indices in [0, {size}), got {src}")
        stop = _NO_CELLS if stop_cells is None else np.asarray(stop_cells, dtype=np.int64)
        out = Search(np.empty(size, dtype=np.float64), np.empty(size, dtype=np.int64),
                     np.zeros(size, dtype=np.uint8), False)
        t0 = time.perf_counter()
        out.complete = shortest_paths(np.ascontiguousarray(traversable, dtype=np.uint8), src, stop, out.dist,
                                      out.parent, self._buckets, out.state)
        self.timings["planning"] += time.perf_counter() - t0
        return out

    def search(self, traversable: np.ndarray, sources, stop_cells=None):
        """`run` as whole-map arrays: (dist (H*W,), inf where unseen; parent (H*W,), -1 where unseen;
        done (H*W,) uint8; complete)."""
        out = self.run(traversable, sources, stop_cells)
        seen = out.state & SEEN != 0
        return (np.where(seen, out.dist, np.inf), np.where(seen, out.parent, -1),
                (out.state & DONE != 0).view(np.uint8), out.complete)


_NO_CELLS = np.zeros(0, dtype=np.int64)


@njit(cache=True, nogil=True)
def nearest_settled(cells, state, dist) -> int:
    """Index into `cells` of the settled one with the least distance (ties: lowest cell); -1 if none."""
    best = -1
    for i in range(cells.size):
        q = cells[i]
        if state[q] & DONE and (best < 0 or dist[q] < dist[cells[best]]
                                or (dist[q] == dist[cells[best]] and q < cells[best])):
            best = i
    return best


class Search:
    """One search's result: `dist` and `parent` are valid where `state` has SEEN."""

    __slots__ = ("complete", "dist", "parent", "state")

    def __init__(self, dist: np.ndarray, parent: np.ndarray, state: np.ndarray, complete: bool):
        self.dist, self.parent, self.state, self.complete = dist, parent, state, complete

    def done(self, cells: np.ndarray) -> np.ndarray:
        return self.state[cells] & DONE != 0

    def distances(self, cells: np.ndarray) -> np.ndarray:
        return np.where(self.state[cells] & SEEN != 0, self.dist[cells], np.inf)


class PathsFrom:
    """Shortest paths from one cell over one traversable map, searched only as far as asked.

    A method that needs every target's distance triggers one full search; one that needs only
    the nearest target stops the search there. Either search then serves the path to the goal.
    `reach` (optional, from `tbde.world.incremental`) answers reachability without a whole-map pass.
    """

    def __init__(self, planner: Planner, traversable: np.ndarray, source: int, reach=None):
        self.planner = planner
        self.traversable = traversable
        self.source = int(source)
        self._result: Search | None = None
        self._reach = reach
        self._reachable = None

    @property
    def reachable(self) -> np.ndarray:
        """bool (H, W): cells a path from the source reaches."""
        if self._reachable is None:
            self._reachable = (self._reach.mask() if self._reach is not None
                               else reachable_from(self.traversable, self.source))
        return self._reachable

    def can_reach(self, cell: int) -> bool:
        """Whether a path from the source reaches the flat cell `cell`."""
        if self._reach is not None and self._reachable is None:
            return bool(self._reach.contains(np.array([int(cell)], dtype=np.int64))[0])
        return bool(self.reachable.flat[int(cell)])

    def _search(self, stop_cells=None) -> None:
        self._result = self.planner.run(self.traversable, self.source, stop_cells)

    def distances(self, cells) -> np.ndarray:
        """float64: exact path lengths (cells) to `cells`, inf where unreachable."""
        if self._result is None or not self._result.complete:
            self._search()
        return self._result.distances(np.asarray(cells, dtype=np.int64))

    def nearest(self, cells) -> int:
        """Index into `cells` of the one with the shortest path (ties: lowest cell index); -1 if none."""
        cells = np.asarray(cells, dtype=np.int64)
        if cells.size == 0:
            return -1
        if self._result is None or not self._result.complete:
            self._search(stop_cells=cells)
        return int(nearest_settled(cells, self._result.state, self._result.dist))

    def path_to(self, cell: int) -> np.ndarray:
        """int64 flat cells of a shortest path from the source to `cell` (source first)."""
        cell = int(cell)
        if self._result is None or not self._result.state[cell] & DONE:
            self._search(stop_cells=[cell])
        if not self._result.state[cell] & DONE:
            raise ValueError(f"cell {divmod(cell, self.traversable.shape[1])} is not reachable")
        out = np.empty(self._result.parent.size, dtype=np.int64)
        n = trace_path(self._result.parent, cell, out)
        return out[:n].copy()


def nearest_traversable(traversable: np.ndarray, cell, reach_cells: int) -> int:
    """Flat index of `cell` (row, col) if traversable, else of the nearest traversable cell within
    `reach_cells` (ties: lowest index), else of `cell` itself. A real robot hugging a wall stands inside
    the wall's inflation; its path starts where it can drive out to."""
    h, w = traversable.shape
    r, c = int(cell[0]), int(cell[1])
    if traversable[r, c]:
        return r * w + c
    r0, r1, c0, c1 = max(r - reach_cells, 0), min(r + reach_cells + 1, h), max(c - reach_cells, 0), \
        min(c + reach_cells + 1, w)
    rr, cc = np.nonzero(traversable[r0:r1, c0:c1])
    if rr.size == 0:
        return r * w + c
    rr, cc = rr + r0, cc + c0
    k = int(np.lexsort((rr * w + cc, (rr - r) ** 2 + (cc - c) ** 2))[0])
    return int(rr[k] * w + cc[k])
