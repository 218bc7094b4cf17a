"""360-degree LiDAR: exact grid visibility inside a range, compiled with numba.

Rays are not sampled at angles (that leaves unscanned gaps between rays far from the robot).
Instead the scan follows the digital straight line (DDA, halves rounded away from zero) from
the robot to every cell in the range disk. The lines are merged into a trie: lines that pass
through the same cells share those nodes and part where they part. A node is visible when its
parent node is visible and free and the step from it is not a diagonal squeeze between two
obstacle cells; a cell is seen when any node on it is visible. So a cell is seen exactly when
the straight line to it (within half a cell) is clear, open space has no gaps, a 1-cell
diagonal wall is opaque, and the scan costs about twice the cells in range.

The world's tick loop calls `scan_marking`, which also flags the map tiles it changes (for
`tbde.world.incremental`) and skips at once the seen cells a scan cannot change. (Walking the trie
depth first, dropping a blocked line's subtree at once, visits half the nodes but took twice the
time: its jumps defeat the branch predictor and the write order the cache.)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from tbde.world.cells import FREE, OBSTACLE, UNKNOWN


@dataclass(frozen=True)
class RayTree:
    """The trie of straight lines to every cell within `radius` cells, parents before children."""

    radius: float
    offsets: np.ndarray  # int32 (K, 2): (d_row, d_col) of each node; entry 0 is the robot's cell
    parents: np.ndarray  # int32 (K,): index of the parent node, -1 for the root
    cells: np.ndarray  # int32 (N, 2): every cell in range once, in row-major order
    cell_of: np.ndarray  # int32 (K,): the row of `cells` each node lies on


def _line_cell(d: int, k: int, steps: int) -> int:
    """Coordinate at step k of the line from 0 to d in `steps` steps: exact rational rounding,
    halves away from zero, so lines are symmetric under reflections."""
    num = d * k
    q, r = divmod(abs(num), steps)
    if 2 * r >= steps:
        q += 1
    return q if num >= 0 else -q


@lru_cache(maxsize=16)
def ray_tree(radius_cells: float) -> RayTree:
    """The visibility trie for a sensor range of `radius_cells` (cells, Euclidean)."""
    if not radius_cells >= 0:
        raise ValueError(f"sensor range must be >= 0 cells, got {radius_cells}")
    r = int(np.floor(radius_cells))
    r2 = radius_cells * radius_cells
    dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
    inside = dr * dr + dc * dc <= r2
    cells = sorted(zip(dr[inside].tolist(), dc[inside].tolist(), strict=True),
                   key=lambda c: (-(c[0] ** 2 + c[1] ** 2), c))
    # Lines to the farthest cells first; a cell already on some line needs no line of its own.
    covered: set[tuple[int, int]] = set()
    children: dict[tuple[int, tuple[int, int]], int] = {}
    nodes: list[tuple[tuple[int, int], int, int]] = [((0, 0), -1, 0)]  # (cell, parent, depth)
    for end in cells:
        if end in covered:
            continue
        steps = max(abs(end[0]), abs(end[1]))
        node = 0
        for k in range(1, steps + 1):
            cell = (_line_cell(end[0], k, steps), _line_cell(end[1], k, steps))
            if cell[0] ** 2 + cell[1] ** 2 > r2:
                break  # rounding stepped out of range: the rest of this line is out too
            covered.add(cell)
            key = (node, cell)
            if key not in children:
                children[key] = len(nodes)
                nodes.append((cell, node, k))
            node = children[key]
    if len(covered | {(0, 0)}) != len(cells):
        raise AssertionError(f"ray trie for radius {radius_cells} misses cells")  # cannot happen
    # Breadth-first order (by depth) so a parent is always walked before its children.
    order = sorted(range(len(nodes)), key=lambda i: (nodes[i][2], nodes[i][0]))
    rank = np.empty(len(nodes), dtype=np.int64)
    rank[order] = np.arange(len(nodes))
    offsets = np.array([nodes[i][0] for i in order], dtype=np.int32).reshape(-1, 2)
    parents = np.array([-1 if nodes[i][1] < 0 else rank[nodes[i][1]] for i in order], dtype=np.int32)
    cells_, cell_of = np.unique(offsets, axis=0, return_inverse=True)
    # Keep memory order (row-major) for the write pass; the robot's cell is node 0.
    cells_ = cells_.astype(np.int32)
    cell_of = cell_of.reshape(-1).astype(np.int32)
    for a in (offsets, parents, cells_, cell_of):
        a.setflags(write=False)
    return RayTree(float(radius_cells), offsets, parents, cells_, cell_of)


@dataclass(frozen=True)
class FlatRays:
    """A RayTree laid out for one map width: flat index offsets, for the compiled scan."""

    reach: int  # largest |offset| on either axis
    rows: np.ndarray  # int64 (K,): row offset of each node (for bounds checks near the edge)
    cols: np.ndarray  # int64 (K,): col offset of each node
    nodes: np.ndarray  # int64 (K,): flat offset of each node
    parents: np.ndarray  # int64 (K,)
    side_a: np.ndarray  # int64 (K,): flat offsets of the two cells beside a diagonal step,
    side_b: np.ndarray  # int64 (K,): 0 and 0 for a straight step
    cell_of: np.ndarray  # int64 (K,)
    cells: np.ndarray  # int64 (N,): flat offset of every cell in range


@lru_cache(maxsize=16)
def flat_rays(radius_cells: float, width: int) -> FlatRays:
    tree = ray_tree(radius_cells)
    off = tree.offsets.astype(np.int64)
    par = tree.parents.astype(np.int64)
    up = off[np.maximum(par, 0)]
    diagonal = (up[:, 0] != off[:, 0]) & (up[:, 1] != off[:, 1])
    side_a = np.where(diagonal, up[:, 0] * width + off[:, 1], 0)
    side_b = np.where(diagonal, off[:, 0] * width + up[:, 1], 0)
    cells = tree.cells.astype(np.int64)
    return FlatRays(
        reach=int(np.abs(off).max()), rows=off[:, 0].copy(), cols=off[:, 1].copy(),
        nodes=off[:, 0] * width + off[:, 1], parents=par, side_a=side_a, side_b=side_b,
        cell_of=tree.cell_of.astype(np.int64), cells=cells[:, 0] * width + cells[:, 1],
    )


@njit(cache=True, nogil=True)
def scan_into(
    truth: np.ndarray,  # uint8 (H, W): 1 = obstacle
    row: int,
    col: int,
    reach: int,  # FlatRays.reach
    rows: np.ndarray,  # FlatRays.rows
    cols: np.ndarray,  # FlatRays.cols
    nodes: np.ndarray,  # FlatRays.nodes
    parents: np.ndarray,  # FlatRays.parents
    side_a: np.ndarray,  # FlatRays.side_a
    side_b: np.ndarray,  # FlatRays.side_b
    cell_of: np.ndarray,  # FlatRays.cell_of
    cells: np.ndarray,  # FlatRays.cells
    open_: np.ndarray,  # uint8 (K,) scratch: node seen and free (its line goes on)
    seen: np.ndarray,  # uint8 (N,) scratch: cell seen
    maps: np.ndarray,  # uint8 (n, H, W): robots' local maps
    members: np.ndarray,  # int64 (m,): robots whose maps receive this scan
    own: np.ndarray,  # uint8 (H, W): cells this robot has scanned itself (for overlap)
    global_map: np.ndarray,  # uint8 (H, W): the server's map
    stamp: np.ndarray,  # int32 (H, W): step id at which a cell was last counted
    step_id: int,
) -> tuple[int, int, int, int, int]:
    """Scan from (row, col) and write what is seen into the members' maps and the global map.

    Two passes: visibility over the trie's nodes, then one write per seen cell. The members
    share one map (they are in contact), so counts are taken on the first one. Returns (new
    cells in the members' map, new obstacle cells there, new free cells in the global map, new
    obstacle cells there, cells scanned again that were known before this step).
    """
    h, w = truth.shape
    t = truth.ravel()
    base = row * w + col
    # Bounds checks only when the range disk crosses the map's edge.
    inside = row - reach >= 0 and col - reach >= 0 and row + reach < h and col + reach < w
    seen[:] = 0
    open_[0] = t[base] == 0
    seen[cell_of[0]] = 1
    for k in range(1, nodes.shape[0]):
        open_[k] = 0
        if not open_[parents[k]]:
            continue
        if not inside:
            r = row + rows[k]
            c = col + cols[k]
            if r < 0 or c < 0 or r >= h or c >= w:
                continue
        sa = side_a[k]
        if sa != 0 and t[base + sa] != 0 and t[base + side_b[k]] != 0:
            continue  # diagonal squeeze between two obstacles
        seen[cell_of[k]] = 1
        open_[k] = t[base + nodes[k]] == 0
    own_flat = own.ravel()
    glob = global_map.ravel()
    st = stamp.ravel()
    mp = maps.reshape(maps.shape[0], h * w)
    first = members[0]
    n_new_local = 0
    n_new_obstacles = 0
    n_new_free = 0
    n_new_wall = 0
    n_repeat = 0
    for i in range(cells.shape[0]):
        if not seen[i]:
            continue
        q = base + cells[i]
        value = OBSTACLE if t[q] != 0 else FREE
        own_flat[q] = 1
        if mp[first, q] == UNKNOWN:
            n_new_local += 1
            if value == OBSTACLE:
                n_new_obstacles += 1
        for m in members:
            if mp[m, q] == UNKNOWN:
                mp[m, q] = value
        if glob[q] == UNKNOWN:
            glob[q] = value
            st[q] = step_id
            if value == FREE:
                n_new_free += 1
            else:
                n_new_wall += 1
        elif st[q] != step_id:
            st[q] = step_id
            n_repeat += 1
    return n_new_local, n_new_obstacles, n_new_free, n_new_wall, n_repeat



@njit(cache=True, nogil=True, inline="always")
def mark_tiles(dirty, q, h, w, shift, margin) -> None:
    """Flag the tiles (2**shift cells square) within `margin` cells of flat cell q as changed."""
    ntc = ((w - 1) >> shift) + 1
    r = q // w
    c = q - r * w
    r0 = max(r - margin, 0) >> shift
    r1 = min(r + margin, h - 1) >> shift
    c0 = max(c - margin, 0) >> shift
    c1 = min(c + margin, w - 1) >> shift
    for tr in range(r0, r1 + 1):
        for tc in range(c0, c1 + 1):
            dirty[tr * ntc + tc] = 1


@njit(cache=True, nogil=True)
def scan_marking(truth, row, col, reach, rows, cols, nodes, parents, side_a, side_b, cell_of, cells,
                 open_, seen, maps, members, own, global_map, stamp, step_id, dirty, shift, margin):
    """`scan_into` for the tick loop: the same scan, writes and counts, and dirty[m] flags the tiles
    of map m that change (row len(maps) for the global map), `margin` cells around each changed cell.

    A seen cell this robot scanned before (own) and that was counted in this step (stamp) changes
    nothing: every current member knows it (networks merge their maps when they join), so it is
    skipped at once. Between decisions a moving robot sees mostly such cells.
    """
    h, w = truth.shape
    t = truth.ravel()
    base = row * w + col
    inside = row - reach >= 0 and col - reach >= 0 and row + reach < h and col + reach < w
    seen[:] = 0
    open_[0] = t[base] == 0
    seen[cell_of[0]] = 1
    for k in range(1, nodes.shape[0]):
        open_[k] = 0
        if not open_[parents[k]]:
            continue
        if not inside:
            r = row + rows[k]
            c = col + cols[k]
            if r < 0 or c < 0 or r >= h or c >= w:
                continue
        sa = side_a[k]
        if sa != 0 and t[base + sa] != 0 and t[base + side_b[k]] != 0:
            continue  # diagonal squeeze between two obstacles
        seen[cell_of[k]] = 1
        open_[k] = t[base + nodes[k]] == 0
    own_flat = own.ravel()
    glob = global_map.ravel()
    st = stamp.ravel()
    mp = maps.reshape(maps.shape[0], h * w)
    first = members[0]
    slot = maps.shape[0]
    n_new_local = n_new_obstacles = n_new_free = n_new_wall = n_repeat = 0
    for i in range(cells.shape[0]):
        if not seen[i]:
            continue
        q = base + cells[i]
        if own_flat[q] != 0 and st[q] == step_id:
            continue
        value = OBSTACLE if t[q] != 0 else FREE
        own_flat[q] = 1
        if mp[first, q] == UNKNOWN:
            n_new_local += 1
            if value == OBSTACLE:
                n_new_obstacles += 1
        for m in members:
            if mp[m, q] == UNKNOWN:
                mp[m, q] = value
                mark_tiles(dirty[m], q, h, w, shift, margin)
        if glob[q] == UNKNOWN:
            glob[q] = value
            st[q] = step_id
            mark_tiles(dirty[slot], q, h, w, shift, margin)
            if value == FREE:
                n_new_free += 1
            else:
                n_new_wall += 1
        elif st[q] != step_id:
            st[q] = step_id
            n_repeat += 1
    return n_new_local, n_new_obstacles, n_new_free, n_new_wall, n_repeat
