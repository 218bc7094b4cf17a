"""Frontier targets: the action space of every method (paper section 4.2).

Two pipelines turn a robot's 8-bit map into one target cell per frontier cluster:

* ``"paper"`` — as written in the paper: Canny edges (thresholds 600/650) on the 8-bit map,
  8-connected components of the edge pixels, each component's centroid, and the free cell
  nearest to that centroid. Its known flaws, kept on purpose: a 1-cell obstacle line between
  free and unknown space has a gradient above the threshold, so seen walls become frontiers
  that can never be cleared; a ring-shaped component puts its centroid (and so its target)
  inside explored space.
* ``"robust"`` (the default) — a frontier cell is a known free cell with an unknown
  4-neighbour; clusters are its 8-connected components; a cluster's target is the reachable
  free cell on or next to the cluster that is closest to the cluster's centroid, so a robot
  standing there scans the cluster.

Both drop clusters smaller than ``min_size`` cells and clusters with no reachable target, and
ignore cells marked *dead* (frontier cells a robot stood next to and could not clear).
"""

from __future__ import annotations

from functools import cached_property

import cv2
import numpy as np
from numba import njit

from tbde.world.cells import FREE, UNKNOWN
from tbde.world.shortest_paths import PathsFrom

PIPELINES = ("robust", "paper")
CANNY_LOW, CANNY_HIGH = 600, 650  # the paper's thresholds


class FrontierTargets:
    """One robot's candidate goals at one decision: the action space.

    cells: int64 (k,), flat index of each target cell; cluster_sizes: int64 (k,), frontier cells in the
    target's cluster; cluster_ids: int64 (k,), the cluster's label in `labels`; labels: int32 (H, W),
    the cluster label of every frontier cell, 0 elsewhere; paths: shortest paths from the robot,
    searched on demand. The labels may instead be given as the frontier cells (`frontier`, flat, in
    any order), their labels (`frontier_labels`) and the map's `shape`; the image is then built only
    when read.
    """

    def __init__(self, cells: np.ndarray, cluster_sizes: np.ndarray, cluster_ids: np.ndarray,
                 labels: np.ndarray | None = None, paths: PathsFrom | None = None, *,
                 frontier: np.ndarray | None = None, frontier_labels: np.ndarray | None = None,
                 shape: tuple[int, int] | None = None):
        self.cells, self.cluster_sizes, self.cluster_ids = cells, cluster_sizes, cluster_ids
        self.paths = paths
        if labels is not None:
            self.__dict__["labels"] = labels
            if frontier is None:
                frontier = np.flatnonzero(labels)
            frontier_labels, shape = labels.ravel()[frontier], labels.shape
        self.frontier, self.frontier_labels, self.shape = frontier, frontier_labels, shape

    def __len__(self) -> int:
        return int(self.cells.size)

    @cached_property
    def labels(self) -> np.ndarray:
        """int32 (H, W): cluster label of every frontier cell, 0 elsewhere (built when first read)."""
        out = np.zeros(self.shape, dtype=np.int32)
        out.flat[self.frontier] = self.frontier_labels
        return out

    @cached_property
    def distances(self) -> np.ndarray:
        """float64 (k,): shortest-path length from the robot to each target, in cells."""
        return self.paths.distances(self.cells)

    def nearest(self) -> int:
        """Index of the target with the shortest path (ties: lowest cell index)."""
        return self.paths.nearest(self.cells)

    def cluster_cells(self, i: int) -> np.ndarray:
        """Flat indices of the frontier cells of target i's cluster, ascending."""
        return np.sort(self.frontier[self.frontier_labels == self.cluster_ids[i]])


def frontier_mask(known: np.ndarray, pipeline: str, dead: np.ndarray | None = None) -> np.ndarray:
    """uint8 (H, W): 1 on the frontier pixels of `pipeline`, excluding `dead` cells."""
    return _frontier_cells(known, pipeline, dead)[0]


def _frontier_cells(known: np.ndarray, pipeline: str, dead: np.ndarray | None):
    """The frontier mask (uint8 H x W) and the flat indices of its cells (row-major)."""
    if pipeline == "robust":
        mask = np.empty(known.shape, dtype=np.uint8)
        no_dead = np.zeros((1, 1), np.uint8)
        cells = _robust_mask(known, no_dead if dead is None else dead, dead is not None, mask)
        return mask, cells
    if pipeline == "paper":
        mask = (cv2.Canny(known, CANNY_LOW, CANNY_HIGH) != 0).view(np.uint8)
        if dead is not None:
            mask &= dead == 0
        return mask, np.flatnonzero(mask)
    raise ValueError(f"frontier pipeline must be one of {PIPELINES}, got {pipeline!r}")


@njit(cache=True, nogil=True)
def _robust_mask(known, dead, use_dead, mask):
    """One pass: the robust frontier mask, and the list of its cells."""
    h, w = known.shape
    cells = np.empty(h * w, dtype=np.int64)
    n = 0
    for r in range(h):
        for c in range(w):
            f = 0
            if known[r, c] == FREE and not (use_dead and dead[r, c] != 0):
                if (
                    (r > 0 and known[r - 1, c] == UNKNOWN)
                    or (r < h - 1 and known[r + 1, c] == UNKNOWN)
                    or (c > 0 and known[r, c - 1] == UNKNOWN)
                    or (c < w - 1 and known[r, c + 1] == UNKNOWN)
                ):
                    f = 1
                    cells[n] = r * w + c
                    n += 1
            mask[r, c] = f
    return cells[:n].copy()


@njit(cache=True, nogil=True)
def _cluster_stats(cells, labels, n_labels):
    """Cell count and centroid (row, col) of every label, from the list of labelled cells."""
    w = labels.shape[1]
    flat = labels.ravel()
    sizes = np.zeros(n_labels, dtype=np.int64)
    centroids = np.zeros((n_labels, 2))
    for q in cells:
        lab = flat[q]
        sizes[lab] += 1
        centroids[lab, 0] += q // w
        centroids[lab, 1] += q % w
    for lab in range(1, n_labels):
        if sizes[lab] > 0:
            centroids[lab, 0] /= sizes[lab]
            centroids[lab, 1] /= sizes[lab]
    return sizes, centroids


@njit(cache=True, nogil=True)
def _robust_targets(cells, labels, n_labels, sizes, centroids, known, reachable, min_size):
    """Per cluster, the reachable free cell on or 8-next to it closest to its centroid."""
    h, w = labels.shape
    flat = labels.ravel()
    best = np.full(n_labels, -1, dtype=np.int64)
    best_d2 = np.full(n_labels, np.inf)
    for q0 in cells:
        lab = flat[q0]
        if sizes[lab] < min_size:
            continue
        r = q0 // w
        c = q0 % w
        cy = centroids[lab, 0]
        cx = centroids[lab, 1]
        for qr in range(max(r - 1, 0), min(r + 2, h)):
            for qc in range(max(c - 1, 0), min(c + 2, w)):
                if known[qr, qc] != FREE or reachable[qr, qc] == 0:
                    continue
                d2 = (qr - cy) ** 2 + (qc - cx) ** 2
                q = qr * w + qc
                if d2 < best_d2[lab] or (d2 == best_d2[lab] and q < best[lab]):
                    best_d2[lab] = d2
                    best[lab] = q
    return best


@njit(cache=True, nogil=True)
def _nearest_free(known, centroids, sizes, min_size):
    """Per cluster, the free cell nearest to its centroid (the paper's rule)."""
    h, w = known.shape
    n = centroids.shape[0]
    best = np.full(n, -1, dtype=np.int64)
    best_d2 = np.full(n, np.inf)
    for r in range(h):
        for c in range(w):
            if known[r, c] != FREE:
                continue
            for lab in range(1, n):
                if sizes[lab] < min_size:
                    continue
                d2 = (r - centroids[lab, 0]) ** 2 + (c - centroids[lab, 1]) ** 2
                if d2 < best_d2[lab]:
                    best_d2[lab] = d2
                    best[lab] = r * w + c
    return best


def frontier_targets(
    known: np.ndarray,
    reachable: np.ndarray,
    pipeline: str = "robust",
    min_size: int = 1,
    dead: np.ndarray | None = None,
    paths: PathsFrom | None = None,
) -> FrontierTargets:
    """The targets of `pipeline` in a map; `reachable` (bool H x W) marks where robots can go.

    `paths` (from the deciding robot) is kept on the result to serve distances and paths.
    """
    mask, cells = _frontier_cells(known, pipeline, dead)
    # Labels from OpenCV; sizes, centroids and targets from the list of frontier cells
    # (cv2's own stats pass over the whole image costs 7x the labelling).
    n_labels, labels = cv2.connectedComponents(mask, connectivity=8, ltype=cv2.CV_32S)
    sizes, centroids = _cluster_stats(cells, labels, n_labels)
    if pipeline == "robust":
        best = _robust_targets(cells, labels, n_labels, sizes, centroids, known, reachable.view(np.uint8),
                               min_size)
    else:
        best = _nearest_free(known, centroids, sizes, min_size)
    best[0] = -1  # label 0 is the background
    ids = np.flatnonzero(best >= 0)
    ids = ids[reachable.ravel()[best[ids]]]
    return FrontierTargets(cells=best[ids], cluster_sizes=sizes[ids], cluster_ids=ids.astype(np.int64),
                           labels=labels, paths=paths, frontier=cells)


@njit(cache=True, nogil=True)
def _is_frontier(known, dead, r, c) -> bool:
    """The robust pipeline's frontier test for one cell."""
    h, w = known.shape
    if known[r, c] != FREE or dead[r, c] != 0:
        return False
    return (
        (r > 0 and known[r - 1, c] == UNKNOWN)
        or (r < h - 1 and known[r + 1, c] == UNKNOWN)
        or (c > 0 and known[r, c - 1] == UNKNOWN)
        or (c < w - 1 and known[r, c + 1] == UNKNOWN)
    )


@njit(cache=True, nogil=True)
def in_live_cluster(known, dead, cell, min_size, queue) -> bool:
    """True if a frontier cell next to `cell` belongs to a cluster of >= min_size cells.

    A bounded breadth-first search: it stops as soon as min_size cells are found.
    """
    h, w = known.shape
    gr = cell // w
    gc = cell % w
    for sr in range(max(gr - 1, 0), min(gr + 2, h)):
        for sc in range(max(gc - 1, 0), min(gc + 2, w)):
            if not _is_frontier(known, dead, sr, sc):
                continue
            queue[0] = sr * w + sc
            count = 1
            head = 0
            while head < count and count < min_size:
                u = queue[head]
                head += 1
                ur = u // w
                uc = u % w
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        vr = ur + dr
                        vc = uc + dc
                        if (dr == 0 and dc == 0) or vr < 0 or vc < 0 or vr >= h or vc >= w:
                            continue
                        if not _is_frontier(known, dead, vr, vc):
                            continue
                        v = vr * w + vc
                        seen = False
                        for q in range(count):
                            if queue[q] == v:
                                seen = True
                                break
                        if not seen and count < min_size:
                            queue[count] = v
                            count += 1
            if count >= min_size:
                return True
    return False


@njit(cache=True, nogil=True)
def goal_is_live(known: np.ndarray, dead: np.ndarray, goal: int) -> bool:
    """True while a robust frontier cell lies in the 3x3 block around `goal`."""
    h, w = known.shape
    gr = goal // w
    gc = goal % w
    for r in range(max(gr - 1, 0), min(gr + 2, h)):
        for c in range(max(gc - 1, 0), min(gc + 2, w)):
            if _is_frontier(known, dead, r, c):
                return True
    return False


def frontier_cells_near(known: np.ndarray, dead: np.ndarray, goal: int, reach: int = 2) -> np.ndarray:
    """Flat indices of the robust frontier cells within ``reach`` cells (a square) of the flat cell ``goal``:
    what a robot standing at a goal it could not clear marks dead."""
    h, w = known.shape
    r, c = divmod(int(goal), w)
    r0, r1, c0, c1 = max(r - reach, 0), min(r + reach + 1, h), max(c - reach, 0), min(c + reach + 1, w)
    rr, cc = np.nonzero(frontier_mask(known[r0:r1, c0:c1], "robust", dead[r0:r1, c0:c1]))
    return (rr + r0) * w + (cc + c0)
