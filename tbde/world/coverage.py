"""The free space an episode's coverage counts: what the team can reach or see.

A free cell counts when a robot can stand on it (the traversable component of the starts) or
when the LiDAR can see it from some cell a robot can stand on. A room behind a gap narrower
than the robot is therefore counted only as far as it can be seen through the gap, and an
episode is not "missing" what no robot could ever map.

Visibility is tested from the candidate cell outwards with the LiDAR's own ray trie (the same
digital straight lines and the same diagonal-squeeze rule): the trie is walked breadth first,
so a cell next to the reachable space is settled after a few nodes, and only cells that truly
cannot be seen cost a whole scan. Only free cells that are not reachable are candidates.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tbde.world.lidar import FlatRays


class CoverageSpaces:
    """The coverage space of one map for each set of start components, computed once: every
    episode started there counts the same cells."""

    def __init__(self, truth: np.ndarray, free_labels: np.ndarray, trav_labels: np.ndarray, rays: FlatRays):
        self._truth, self._free, self._trav, self._rays = truth, free_labels, trav_labels, rays
        self._cache: dict[tuple, np.ndarray] = {}

    def of_starts(self, starts: np.ndarray) -> np.ndarray:
        """Bool (H, W), read-only: the space a team starting at flat cells ``starts`` can reach or see."""
        key = (tuple(np.unique(self._free.flat[starts])), tuple(np.unique(self._trav.flat[starts])))
        if key not in self._cache:
            region = np.isin(self._free, key[0])  # 4-connected: no seeing past a diagonal squeeze
            reachable = np.isin(self._trav, key[1]) & (self._trav != 0)
            space = coverage_space(self._truth, region, reachable, self._rays)
            space.setflags(write=False)
            self._cache[key] = space
        return self._cache[key]


def coverage_space(truth: np.ndarray, region: np.ndarray, reachable: np.ndarray, rays: FlatRays
                   ) -> np.ndarray:
    """Bool (H, W): the cells of ``region`` (free cells 4-connected to the starts) that lie in
    ``reachable`` (where a robot can stand) or that the LiDAR of range ``rays`` sees from it."""
    truth = np.ascontiguousarray(truth, dtype=np.uint8)
    counted = region & reachable
    candidates = np.flatnonzero((region & ~reachable).ravel())
    if candidates.size:
        seen = _seen_from(truth, np.ascontiguousarray(reachable, dtype=np.uint8), candidates, rays.reach,
                          rays.rows, rays.cols, rays.nodes, rays.parents, rays.side_a, rays.side_b)
        counted.flat[candidates[seen.astype(bool)]] = True
    return counted


@njit(cache=True, nogil=True)
def _seen_from(truth, reachable, candidates, reach, rows, cols, nodes, parents, side_a, side_b):
    h, w = truth.shape
    t = truth.ravel()
    ok = reachable.ravel()
    open_ = np.zeros(nodes.shape[0], dtype=np.uint8)
    out = np.zeros(candidates.shape[0], dtype=np.uint8)
    for i in range(candidates.shape[0]):
        base = candidates[i]
        row, col = base // w, base % w
        inside = row - reach >= 0 and col - reach >= 0 and row + reach < h and col + reach < w
        open_[0] = 1  # the candidate is free
        for k in range(1, nodes.shape[0]):
            open_[k] = 0
            if not open_[parents[k]]:
                continue
            if not inside:
                r, c = row + rows[k], col + cols[k]
                if r < 0 or c < 0 or r >= h or c >= w:
                    continue
            sa = side_a[k]
            if sa != 0 and t[base + sa] != 0 and t[base + side_b[k]] != 0:
                continue  # diagonal squeeze between two obstacles
            q = base + nodes[k]
            if ok[q]:
                out[i] = 1
                break
            open_[k] = t[q] == 0
    return out
