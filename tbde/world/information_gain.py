"""Information gain of a robot's frontier targets: the unknown area a scan from each would see.

It reads only a `RobotView` (the deciding robot's own map and targets); nothing touches the world.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.lidar import ray_tree
from tbde.world.world import RobotView


# ------------------------------------------------------------------ information gain
@dataclass(frozen=True)
class GainRays:
    """The LiDAR's trie of straight lines (`tbde.world.lidar.ray_tree`) in depth-first order for one
    map width: `skip[k]` is the node after k's subtree, so a blocked line is dropped at once."""

    rows: np.ndarray  # int64 (K,): row offset of each node
    cols: np.ndarray  # int64 (K,)
    nodes: np.ndarray  # int64 (K,): flat offset
    side_a: np.ndarray  # int64 (K,): flat offsets of the two cells beside a diagonal step (0, 0 if straight)
    side_b: np.ndarray
    cell_of: np.ndarray  # int64 (K,): index of the node's cell among the cells in range
    skip: np.ndarray  # int64 (K,)
    n_cells: int


@lru_cache(maxsize=8)
def gain_rays(radius_cells: float, width: int) -> GainRays:
    """Built once per (radius, width) from the LiDAR's own trie, so gain and scan agree exactly."""
    tree = ray_tree(radius_cells)
    off = tree.offsets.astype(np.int64)
    parents = tree.parents.astype(np.int64)
    n = len(parents)
    children: list[list[int]] = [[] for _ in range(n)]
    for k in range(1, n):
        children[parents[k]].append(k)
    order = np.empty(n, dtype=np.int64)
    end = np.empty(n, dtype=np.int64)  # in depth-first positions
    pos = 0
    stack = [(0, False)]
    while stack:  # iterative preorder with subtree ends (once per radius and width, cached)
        node, closing = stack.pop()
        if closing:
            end[node] = pos
            continue
        order[pos] = node
        pos += 1
        stack.append((node, True))
        stack.extend((child, False) for child in reversed(children[node]))
    up = off[np.maximum(parents, 0)]
    diagonal = (up[:, 0] != off[:, 0]) & (up[:, 1] != off[:, 1])
    side_a = np.where(diagonal, up[:, 0] * width + off[:, 1], 0)
    side_b = np.where(diagonal, off[:, 0] * width + up[:, 1], 0)
    o = order
    return GainRays(
        rows=off[o, 0].copy(), cols=off[o, 1].copy(), nodes=off[o, 0] * width + off[o, 1],
        side_a=side_a[o], side_b=side_b[o], cell_of=tree.cell_of.astype(np.int64)[o], skip=end[o],
        n_cells=int(tree.cells.shape[0]),
    )


@njit(cache=True, nogil=True)
def _coarse_2(known, opaque, weight):
    """_coarse for f = 2 with the four loads written out (10x the generic loop's speed)."""
    hb, wb = opaque.shape
    for rb in range(hb):
        r0 = 2 * rb
        for cb in range(wb):
            c0 = 2 * cb
            a = known[r0, c0]
            b = known[r0, c0 + 1]
            c = known[r0 + 1, c0]
            d = known[r0 + 1, c0 + 1]
            o = (a == OBSTACLE) | (b == OBSTACLE) | (c == OBSTACLE) | (d == OBSTACLE)
            opaque[rb, cb] = o
            weight[rb, cb] = 0 if o else (a == UNKNOWN) + (b == UNKNOWN) + (c == UNKNOWN) + (d == UNKNOWN)


@njit(cache=True, nogil=True)
def _coarse_f(known, f, opaque, weight):
    hb, wb = opaque.shape
    for rb in range(hb):
        for cb in range(wb):
            o = False
            n = 0
            for i in range(f):
                row = known[rb * f + i]
                for j in range(f):
                    v = row[cb * f + j]
                    o |= v == OBSTACLE
                    n += v == UNKNOWN
            opaque[rb, cb] = o
            weight[rb, cb] = 0 if o else n


def _coarse(known: np.ndarray, f: int) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of f x f cells: (opaque uint8, weight int32); a block is opaque if any of its cells
    is an obstacle, else weighted by its unknown cells (a map whose size is not a multiple of f
    is padded with free cells)."""
    if f == 1:
        return (known == OBSTACLE).view(np.uint8), (known == UNKNOWN).astype(np.int32)
    h, w = known.shape
    ph, pw = -h % f, -w % f
    if ph or pw:
        known = np.pad(known, ((0, ph), (0, pw)), constant_values=FREE)
    shape = (known.shape[0] // f, known.shape[1] // f)
    opaque = np.empty(shape, dtype=np.uint8)
    weight = np.empty(shape, dtype=np.int32)
    if f == 2:
        _coarse_2(known, opaque, weight)
    else:
        _coarse_f(known, f, opaque, weight)
    return opaque, weight


@njit(cache=True, nogil=True)
def _visible_weight(opaque, weight, targets, rows, cols, nodes, side_a, side_b, cell_of, skip, n_cells, out):
    """For each target cell, the total weight of the cells a 360-degree scan from it would see.

    The LiDAR's visibility rule: a node is seen when its parent is seen and not opaque and the
    step is not a diagonal squeeze between two opaque cells. Unknown cells are see-through (the
    optimistic assumption of NBV methods), so the count is an upper bound of what the scan
    will reveal. Depth-first: a blocked node skips its whole subtree.
    """
    h, w = opaque.shape
    op = opaque.ravel()
    wt = weight.ravel()
    n_nodes = nodes.shape[0]
    seen = np.empty(n_cells, dtype=np.uint8)
    for ti in range(targets.shape[0]):
        base = targets[ti]
        row = base // w
        col = base - row * w
        seen[:] = 0
        seen[cell_of[0]] = 1
        count = np.int64(wt[base])
        k = 1
        while k < n_nodes:
            r = row + rows[k]
            c = col + cols[k]
            if r < 0 or c < 0 or r >= h or c >= w:
                k = skip[k]  # a straight line that left the map never comes back
                continue
            sa = side_a[k]
            if sa != 0 and op[base + sa] != 0 and op[base + side_b[k]] != 0:
                k = skip[k]  # diagonal squeeze between two obstacles
                continue
            q = base + nodes[k]
            if op[q] != 0:
                k = skip[k]  # seen, but the lines through it stop
                continue
            ci = cell_of[k]
            if seen[ci] == 0:
                seen[ci] = 1
                count += wt[q]
            k += 1
        out[ti] = count


def information_gain(view: RobotView, range_m: float | None = None, coarse: int = 2) -> np.ndarray:
    """float64 (k,): unknown area (m^2) visible from each target within `range_m` (default: the LiDAR range).

    Grid visibility with the LiDAR's own line trie on the robot's map, unknown cells see-through
    and obstacles opaque (the unexplored area the sensor covers from the target, as in Burgard et
    al. 2005 and González-Baños & Latombe 2002). `coarse` = f > 1 evaluates it on blocks of f x f
    cells (a block is opaque if it holds an obstacle; it counts its unknown cells): f = 2 cuts the
    trie 4.4x (8.7k instead of 38k nodes for 8 m at 0.1 m) for about 0.1 ms per decision on
    222 x 222 maps; f = 1 is exact.
    """
    f = int(coarse)
    if f < 1:
        raise ValueError(f"coarse must be an integer >= 1, got {coarse!r}")
    known = np.ascontiguousarray(view.local_map)
    h, w = known.shape
    opaque, weight = _coarse(known, f)
    wb = opaque.shape[1]
    radius = (view.config.sensor_range_m if range_m is None else range_m) / view.resolution / f
    rays = gain_rays(float(radius), wb)
    cells = np.ascontiguousarray(view.targets.cells, dtype=np.int64)
    blocks = (cells // w) // f * wb + (cells % w) // f
    out = np.zeros(cells.size, dtype=np.int64)
    if cells.size:
        _visible_weight(opaque, weight, blocks, rays.rows, rays.cols, rays.nodes, rays.side_a, rays.side_b,
                        rays.cell_of, rays.skip, rays.n_cells, out)
    return out * view.resolution**2
