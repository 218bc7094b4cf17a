"""Compiled kernels of `tbde.world.incremental`: a map's traversability, frontier cells and
4-connected components kept per square tile, and what is read off them at a decision.

A map is cut into tiles of 2**shift cells. Every tile holds its traversable mask, its frontier
cells (a list) and the 4-connected components of its traversable cells ("nodes", numbered
t * maxc + k in tile t); the links between the nodes of neighbouring tiles are kept per tile side.
A tile is recomputed only when a cell within reach of it changed; reachability is then a
union-find over the nodes (a few per tile), and frontier clusters are labelled from the list of
frontier cells alone. Nothing here walks the whole map.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tbde.world.cells import FREE, OBSTACLE, UNKNOWN


@njit(cache=True, nogil=True)
def update_tiles(known, dead, tiles, shift, offsets, robust, trav, front, fcount, fcells, loc, ncomp, maxc):
    """Recompute the traversable mask (known free, no known obstacle at `offsets`), the robust
    frontier mask (with `robust`) and, where the traversable mask changed, the tile's nodes.
    Returns the tiles whose nodes were renumbered."""
    h, w = known.shape
    size = 1 << shift
    ntc = ((w - 1) >> shift) + 1
    relabelled = np.zeros(tiles.size, dtype=np.int64)
    n_relabelled = 0
    queue = np.empty(size * size, dtype=np.int64)
    for t in tiles:
        r0 = (t // ntc) << shift
        c0 = (t % ntc) << shift
        r1 = min(r0 + size, h)
        c1 = min(c0 + size, w)
        changed = False
        for r in range(r0, r1):
            for c in range(c0, c1):
                v = 0
                if known[r, c] == FREE:
                    v = 1
                    for d in range(offsets.shape[0]):
                        rr = r + offsets[d, 0]
                        cc = c + offsets[d, 1]
                        if 0 <= rr < h and 0 <= cc < w and known[rr, cc] == OBSTACLE:
                            v = 0
                            break
                if v != trav[r, c]:
                    trav[r, c] = v
                    changed = True
        if robust:
            n = 0
            for r in range(r0, r1):
                for c in range(c0, c1):
                    f = 0
                    if known[r, c] == FREE and dead[r, c] == 0 and (
                        (r > 0 and known[r - 1, c] == UNKNOWN)
                        or (r < h - 1 and known[r + 1, c] == UNKNOWN)
                        or (c > 0 and known[r, c - 1] == UNKNOWN)
                        or (c < w - 1 and known[r, c + 1] == UNKNOWN)
                    ):
                        f = 1
                        fcells[t, n] = r * w + c
                        n += 1
                    front[r, c] = f
            fcount[t] = n
        if changed:
            _label_tile(trav, loc, r0, r1, c0, c1, t * maxc, queue, ncomp, t)
            relabelled[n_relabelled] = t
            n_relabelled += 1
    return relabelled[:n_relabelled]


@njit(cache=True, nogil=True)
def _label_tile(trav, loc, r0, r1, c0, c1, base, queue, ncomp, t):
    """Number the 4-connected components of the traversable cells of one tile base, base + 1, ..."""
    w = trav.shape[1]
    for r in range(r0, r1):
        for c in range(c0, c1):
            loc[r, c] = -1
    k = 0
    for r in range(r0, r1):
        for c in range(c0, c1):
            if trav[r, c] == 0 or loc[r, c] >= 0:
                continue
            loc[r, c] = base + k
            queue[0] = r * w + c
            head, tail = 0, 1
            while head < tail:
                u = queue[head]
                head += 1
                ur, uc = u // w, u % w
                for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    vr, vc = ur + dr, uc + dc
                    if r0 <= vr < r1 and c0 <= vc < c1 and trav[vr, vc] and loc[vr, vc] < 0:
                        loc[vr, vc] = base + k
                        queue[tail] = vr * w + vc
                        tail += 1
            k += 1
    ncomp[t] = k


@njit(cache=True, nogil=True)
def collect_tiles(front, tiles, shift, fcount, fcells):
    """Rebuild the frontier lists of `tiles` from the frontier mask (the paper's pipeline)."""
    h, w = front.shape
    size = 1 << shift
    ntc = ((w - 1) >> shift) + 1
    for t in tiles:
        r0 = (t // ntc) << shift
        c0 = (t % ntc) << shift
        n = 0
        for r in range(r0, min(r0 + size, h)):
            for c in range(c0, min(c0 + size, w)):
                if front[r, c]:
                    fcells[t, n] = r * w + c
                    n += 1
        fcount[t] = n


@njit(cache=True, nogil=True)
def update_links(tiles, shift, trav, loc, east, east_n, south, south_n):
    """Relink the sides of renumbered tiles: node pairs across each side, repeats dropped."""
    h, w = trav.shape
    size = 1 << shift
    ntr = ((h - 1) >> shift) + 1
    ntc = ((w - 1) >> shift) + 1
    for t in tiles:
        tr, tc = t // ntc, t % ntc
        for side in range(4):
            if side == 0:
                a, vertical = t, True  # t's east side
            elif side == 1:
                a, vertical = t, False  # t's south side
            elif side == 2:
                a, vertical = t - 1, True  # the west neighbour's east side
            else:
                a, vertical = t - ntc, False  # the north neighbour's south side
            if (side == 2 and tc == 0) or (side == 3 and tr == 0):
                continue
            ar, ac = a // ntc, a % ntc
            if (vertical and ac + 1 >= ntc) or (not vertical and ar + 1 >= ntr):
                continue
            n = 0
            last_a = last_b = -1
            for i in range(size):
                if vertical:
                    r, c = (ar << shift) + i, (ac << shift) + size - 1
                    if r >= h:
                        break
                    r2, c2 = r, c + 1
                else:
                    r, c = (ar << shift) + size - 1, (ac << shift) + i
                    if c >= w:
                        break
                    r2, c2 = r + 1, c
                if trav[r, c] and trav[r2, c2]:
                    x, y = loc[r, c], loc[r2, c2]
                    if x != last_a or y != last_b:
                        if vertical:
                            east[a, n, 0], east[a, n, 1] = x, y
                        else:
                            south[a, n, 0], south[a, n, 1] = x, y
                        n += 1
                        last_a, last_b = x, y
            if vertical:
                east_n[a] = n
            else:
                south_n[a] = n


@njit(cache=True, nogil=True)
def _find(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(cache=True, nogil=True)
def build_roots(ncomp, maxc, east, east_n, south, south_n, parent, root):
    """root[node]: one representative per connected set of nodes (the map's 4-components)."""
    for t in range(ncomp.size):
        for k in range(ncomp[t]):
            parent[t * maxc + k] = t * maxc + k
    for t in range(ncomp.size):
        for links, n in ((east, east_n[t]), (south, south_n[t])):
            for e in range(n):
                a = _find(parent, links[t, e, 0])
                b = _find(parent, links[t, e, 1])
                if a < b:
                    parent[b] = a
                elif b < a:
                    parent[a] = b
    for t in range(ncomp.size):
        for k in range(ncomp[t]):
            root[t * maxc + k] = _find(parent, t * maxc + k)


@njit(cache=True, nogil=True, inline="always")
def in_reach(q, trav, loc, root, roots, extra) -> bool:
    """Whether flat cell q lies in a component listed in `roots`, or is one of the `extra` cells."""
    if trav[q]:
        rt = root[loc[q]]
        for x in roots:
            if x == rt:
                return True
        return False
    for x in extra:
        if x == q:
            return True
    return False


@njit(cache=True, nogil=True)
def reach_of(sources, trav, loc, root, w, h):
    """The components a robot at each source reaches (a source off the traversable cells joins those
    of its 4-neighbours, as `reachable_from` lets it), and the sources that are not traversable."""
    t = trav.ravel()
    lc = loc.ravel()
    roots = np.empty(5 * sources.size, dtype=np.int32)
    extra = np.empty(sources.size, dtype=np.int64)
    n_roots = n_extra = 0
    for s in sources:
        if t[s]:
            roots[n_roots] = root[lc[s]]
            n_roots += 1
            continue
        extra[n_extra] = s
        n_extra += 1
        r, c = s // w, s % w
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            vr, vc = r + dr, c + dc
            if 0 <= vr < h and 0 <= vc < w and t[vr * w + vc]:
                roots[n_roots] = root[lc[vr * w + vc]]
                n_roots += 1
    return roots[:n_roots].copy(), extra[:n_extra].copy()


@njit(cache=True, nogil=True)
def contains(cells, trav, loc, root, roots, extra):
    out = np.empty(cells.size, dtype=np.bool_)
    t = trav.ravel()
    lc = loc.ravel()
    for i in range(cells.size):
        out[i] = in_reach(cells[i], t, lc, root, roots, extra)
    return out


@njit(cache=True, nogil=True)
def reach_mask(trav, loc, root, roots, extra):
    """bool (H, W) of what `contains` answers, for a caller that wants the whole map."""
    h, w = trav.shape
    out = np.zeros((h, w), dtype=np.bool_)
    t = trav.ravel()
    lc = loc.ravel()
    flat = out.ravel()
    for q in range(h * w):
        if t[q]:
            flat[q] = in_reach(q, t, lc, root, roots, extra)
    for q in extra:
        flat[q] = True
    return out


@njit(cache=True, nogil=True)
def gather(fcount, fcells):
    out = np.empty(fcount.sum(), dtype=np.int64)
    n = 0
    for t in range(fcount.size):
        for i in range(fcount[t]):
            out[n] = fcells[t, i]
            n += 1
    return out


@njit(cache=True, nogil=True)
def label_clusters(front, cells, scratch):
    """8-connected components of the frontier cells, numbered as OpenCV numbers them (by the
    first 2x2 block of each in raster order: a block lies in one component). Returns each
    cell's label, the label count (background included), sizes and centroids (row, col).
    `scratch` (int32 H*W) must be zero and is left zero."""
    h, w = front.shape
    f = front.ravel()
    n = cells.size
    queue = np.empty(n, dtype=np.int64)
    first = np.empty(n + 1, dtype=np.int64)
    size = np.zeros(n + 1, dtype=np.int64)
    sums = np.zeros((n + 1, 2))
    bw = (w + 1) // 2
    k = 0
    for i in range(n):
        q0 = cells[i]
        if scratch[q0] != 0:
            continue
        k += 1
        scratch[q0] = k
        queue[0] = q0
        head, tail = 0, 1
        key = (q0 // w // 2) * bw + (q0 % w) // 2
        while head < tail:
            u = queue[head]
            head += 1
            ur, uc = u // w, u % w
            key = min(key, (ur // 2) * bw + uc // 2)
            size[k] += 1
            sums[k, 0] += ur
            sums[k, 1] += uc
            for vr in range(max(ur - 1, 0), min(ur + 2, h)):
                for vc in range(max(uc - 1, 0), min(uc + 2, w)):
                    v = vr * w + vc
                    if f[v] and scratch[v] == 0:
                        scratch[v] = k
                        queue[tail] = v
                        tail += 1
        first[k] = key
    rank = np.empty(k + 1, dtype=np.int64)
    rank[0] = 0
    order = np.argsort(first[1 : k + 1])
    for j in range(k):
        rank[order[j] + 1] = j + 1
    labels = np.empty(n, dtype=np.int32)
    for i in range(n):
        labels[i] = rank[scratch[cells[i]]]
        scratch[cells[i]] = 0
    sizes = np.zeros(k + 1, dtype=np.int64)
    centroids = np.zeros((k + 1, 2))
    for p in range(1, k + 1):
        sizes[rank[p]] = size[p]
        centroids[rank[p], 0] = sums[p, 0] / size[p]
        centroids[rank[p], 1] = sums[p, 1] / size[p]
    return labels, k + 1, sizes, centroids


@njit(cache=True, nogil=True)
def robust_targets(cells, labels, n_labels, sizes, centroids, known, min_size, trav, loc, root, roots, extra):
    """`frontiers._robust_targets` with reachability read from the tile components."""
    h, w = known.shape
    t = trav.ravel()
    lc = loc.ravel()
    best = np.full(n_labels, -1, dtype=np.int64)
    best_d2 = np.full(n_labels, np.inf)
    for i in range(cells.size):
        lab = labels[i]
        if sizes[lab] < min_size:
            continue
        r, c = cells[i] // w, cells[i] % w
        cy, cx = centroids[lab, 0], centroids[lab, 1]
        for qr in range(max(r - 1, 0), min(r + 2, h)):
            for qc in range(max(c - 1, 0), min(c + 2, w)):
                q = qr * w + qc
                if known[qr, qc] != FREE or not in_reach(q, t, lc, root, roots, extra):
                    continue
                d2 = (qr - cy) ** 2 + (qc - cx) ** 2
                if d2 < best_d2[lab] or (d2 == best_d2[lab] and q < best[lab]):
                    best_d2[lab] = d2
                    best[lab] = q
    return best


@njit(cache=True, nogil=True)
def nearest_free(known, centroids, sizes, min_size):
    """`frontiers._nearest_free` by square rings around each centroid: the free cell nearest to it
    (ties: lowest index)."""
    h, w = known.shape
    n = centroids.shape[0]
    best = np.full(n, -1, dtype=np.int64)
    for lab in range(1, n):
        if sizes[lab] < min_size:
            continue
        cy, cx = centroids[lab, 0], centroids[lab, 1]
        r0, c0 = int(np.floor(cy)), int(np.floor(cx))
        best_d2 = np.inf
        ring = 0
        while True:
            lo_r, hi_r, lo_c, hi_c = r0 - ring, r0 + ring, c0 - ring, c0 + ring
            for r in range(max(lo_r, 0), min(hi_r, h - 1) + 1):
                step = 1 if (r == lo_r or r == hi_r) else 2 * ring
                for c in range(lo_c, hi_c + 1, step):
                    if 0 <= c < w and known[r, c] == FREE:
                        d2 = (r - cy) ** 2 + (c - cx) ** 2
                        q = r * w + c
                        if d2 < best_d2 or (d2 == best_d2 and q < best[lab]):
                            best_d2 = d2
                            best[lab] = q
            # A cell beyond ring k is more than k away along one axis (the centroid lies in the
            # cell (r0, c0)), so once best_d2 <= k**2 no farther cell is as near.
            if best_d2 <= ring * ring or (lo_r <= 0 and lo_c <= 0 and hi_r >= h - 1 and hi_c >= w - 1):
                break
            ring += 1
    return best
