"""DME-DRL's direction action (He et al. 2020; TBDE-Net paper 6.1): a direction sector -> a target.

The plane around the robot is cut into ``n`` equal sectors; sector 0 is centred on east (+col),
the others follow counterclockwise as seen on the map (north is -row). A direction stands for
the nearest frontier target in its sector, nearest by the planner's path length (the metric
nearest frontier uses; ties: the lower cell index). A sector without a target is not a choice:
its mask is False, so the policy's masked categorical runs over the sectors that hold one.
"""

from __future__ import annotations

import numpy as np


def sector_of(cell: tuple[int, int], target_cells: np.ndarray, w: int, n: int) -> np.ndarray:
    """The sector (0..n-1) of each flat target cell around ``cell`` (row, col)."""
    if n < 1:
        raise ValueError(f"the number of sectors must be >= 1, got {n}")
    t = np.asarray(target_cells, dtype=np.int64)
    dr = (t // w - int(cell[0])).astype(np.float64)
    dc = (t % w - int(cell[1])).astype(np.float64)
    angle = np.arctan2(-dr, dc)  # counterclockwise from east, north up
    width = 2.0 * np.pi / n
    # a ray on a boundary belongs to the sector counterclockwise of it; the epsilon absorbs the
    # rounding of arctan2 (e.g. due south with 6 sectors)
    return (np.floor((angle + width / 2.0) / width + 1e-9).astype(np.int64)) % n


def sector_targets(cell: tuple[int, int], target_cells: np.ndarray, distances: np.ndarray, w: int,
                   n: int) -> tuple[np.ndarray, np.ndarray]:
    """(cells int64 (n,), mask bool (n,)): each sector's nearest target (-1 and False: none)."""
    t = np.asarray(target_cells, dtype=np.int64)
    d = np.asarray(distances, dtype=np.float64)
    if t.shape != d.shape:
        raise ValueError(f"target_cells {t.shape} and distances {d.shape} must have the same shape")
    cells = np.full(n, -1, dtype=np.int64)
    mask = np.zeros(n, dtype=bool)
    if t.size == 0:
        return cells, mask
    sector = sector_of(cell, t, w, n)
    order = np.lexsort((t, d, sector))  # by sector, then path length, then cell index
    first = np.ones(order.size, dtype=bool)
    first[1:] = sector[order][1:] != sector[order][:-1]
    best = order[first]
    cells[sector[best]] = t[best]
    mask[sector[best]] = True
    return cells, mask
