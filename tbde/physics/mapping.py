"""Log-odds occupancy mapping of LiDAR scans, and the merge of maps shared between robots.

Rows follow `tbde.world.maps.GridMap` (row 0 = top = largest y); `tbde.physics.scene.xy_to_cell` is the
world-to-cell conversion, which the kernel repeats in its own arithmetic (u = x / res, v = H - y / res).

A ray with no return clears free space up to ``max_range``, as the LiDAR reports a dropout like no
return: a wall cell seen by the other scans keeps its hits, but a ray that drops out in two scans
marks the cells behind its wall free. Static scans with noise and no dropout call no cell wrong
(tests/test_physics_scene.py).
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numba import njit

from tbde.config import need
from tbde.physics.config import MappingConfig
from tbde.physics.scene import xy_to_cell

__all__ = ["LogOddsMap", "merge"]


@njit(cache=True)
def _add(logodds: np.ndarray, row: int, col: int, delta: float, l_min: float, l_max: float) -> None:
    logodds[row, col] = min(max(logodds[row, col] + delta, l_min), l_max)


@njit(cache=True)
def _integrate(logodds: np.ndarray, x0: float, y0: float, yaw: float, angles: np.ndarray, ranges: np.ndarray,
               obstacle: np.ndarray, max_range: float, res: float, l_hit: float, l_miss: float, l_min: float,
               l_max: float, window: float) -> None:
    """Amanatides-Woo traversal of every ray; each cell is updated at most once per ray.

    A return at range r (cells) is uncertain within [r - window, r + window]. Cells entered before
    that window are misses. If the ray crosses exactly one cell boundary inside the window, the cell
    it enters there is the hit (walls start on cell boundaries, so a hit on a wall face lands in the
    wall cell); with no boundary inside, the cell holding r is; with two or more (the ray clips a
    corner) it is ambiguous and those cells are left alone, so no clipped corner gets a false hit or miss.
    A NaN range (a lost return) carries no information and is skipped; a return with ``obstacle`` False
    (it hit a teammate) clears the cells before its window and marks no hit.
    """
    h, w = logodds.shape
    u0 = x0 / res  # column coordinate, in cells
    v0 = h - y0 / res  # row coordinate, in cells (grows downwards)
    for k in range(angles.shape[0]):
        a = yaw + angles[k]
        du = math.cos(a)
        dv = -math.sin(a)
        if math.isnan(ranges[k]):
            continue
        r = ranges[k] / res
        returned = ranges[k] <= max_range  # inf: nothing within range, free space up to max_range
        hit = returned and obstacle[k]
        lo = r - window if returned else max_range / res
        hi = (r + window if hit else lo) if returned else max_range / res
        col = int(math.floor(u0))
        row = int(math.floor(v0))
        if du > 0:
            step_c, t_c, dt_c = 1, (col + 1 - u0) / du, 1.0 / du
        elif du < 0:
            step_c, t_c, dt_c = -1, (u0 - col) / -du, -1.0 / du
        else:
            step_c, t_c, dt_c = 0, math.inf, math.inf
        if dv > 0:
            step_r, t_r, dt_r = 1, (row + 1 - v0) / dv, 1.0 / dv
        elif dv < 0:
            step_r, t_r, dt_r = -1, (v0 - row) / -dv, -1.0 / dv
        else:
            step_r, t_r, dt_r = 0, math.inf, math.inf
        t_entry = -1.0  # the sensor's own cell counts as entered before any window
        pend_r, pend_c = -1, -1  # the last cell entered before the window: miss, or the hit
        n_in, first_r, first_c = 0, -1, -1
        inside = True
        while True:
            if not (0 <= row < h and 0 <= col < w):
                inside = False
                break
            t_exit = min(t_c, t_r)
            if t_entry < lo:
                if pend_r >= 0:
                    _add(logodds, pend_r, pend_c, l_miss, l_min, l_max)
                pend_r, pend_c = row, col
            else:
                n_in += 1
                if n_in == 1:
                    first_r, first_c = row, col
            if t_exit > hi:
                break
            t_entry = t_exit
            if t_c < t_r:
                col += step_c
                t_c += dt_c
            else:
                row += step_r
                t_r += dt_r
        if pend_r >= 0:
            # The pending cell holds the return only if the ray ended there and no boundary came after.
            ends_here = hit and inside and n_in == 0
            _add(logodds, pend_r, pend_c, l_hit if ends_here else l_miss, l_min, l_max)
        if hit and n_in == 1:
            _add(logodds, first_r, first_c, l_hit, l_min, l_max)


class LogOddsMap:
    """A robot's occupancy belief: float32 log-odds per cell, 0 = unknown."""

    def __init__(self, shape: tuple[int, int], resolution: float, config: MappingConfig):
        ok = (isinstance(shape, tuple | list) and len(shape) == 2
              and all(isinstance(s, numbers.Integral) and not isinstance(s, bool) and s > 0 for s in shape))
        need(ok, "shape", "a pair (H, W) of positive integers", shape)
        need(isinstance(resolution, numbers.Real) and 0 < resolution < math.inf, "resolution",
             "a finite number > 0 (metres per cell)", resolution)
        need(isinstance(config, MappingConfig), "mapping", "a MappingConfig", type(config).__name__)
        self.shape = (int(shape[0]), int(shape[1]))
        self.resolution = float(resolution)
        self.config = config
        self.logodds = np.zeros(self.shape, dtype=np.float32)

    def integrate(self, pose, angles, ranges, max_range: float, obstacle=None) -> None:
        """Add one scan taken at pose (x, y, yaw); `angles` relative to the heading, `ranges` with inf
        (or anything > max_range) for no return within range and NaN for a lost return (skipped).
        ``obstacle`` (bool per ray, default all True): False for returns off a teammate, which clear the
        space before them but are not walls."""
        x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
        need(math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw), "pose", "3 finite numbers",
             (x, y, yaw))
        (h, w), res = self.shape, self.resolution
        row, col = xy_to_cell(x, y, h, res)
        need(0 <= row < h and 0 <= col < w, "pose",
             f"inside the map (x in 0..{w * res} m, y in 0..{h * res} m)", (x, y))
        a = np.ascontiguousarray(angles, dtype=np.float64)
        r = np.ascontiguousarray(ranges, dtype=np.float64)
        need(a.ndim == 1 and a.shape == r.shape, "ranges", f"1-D like angles {a.shape}", r.shape)
        need(bool(np.isfinite(a).all()), "angles", "finite", "non-finite values")
        need(bool((np.isnan(r) | (r >= 0)).all()), "ranges", ">= 0 (inf or nan: no return)",
             "negative values")
        need(isinstance(max_range, numbers.Real) and 0 < max_range < math.inf, "max_range",
             "a finite number > 0", max_range)
        hits = (np.ones(a.shape, dtype=np.bool_) if obstacle is None
                else np.ascontiguousarray(obstacle, dtype=np.bool_))
        need(hits.shape == a.shape, "obstacle", f"one flag per ray {a.shape}", hits.shape)
        c = self.config
        _integrate(self.logodds, x, y, yaw, a, r, hits, float(max_range), self.resolution,
                   np.float32(c.l_hit), np.float32(c.l_miss), np.float32(c.l_min), np.float32(c.l_max),
                   float(c.hit_window_cells))

    def occupied(self) -> np.ndarray:
        """bool (H, W): cells believed occupied (l >= l_occupied)."""
        return self.logodds >= np.float32(self.config.l_occupied)

    def free(self) -> np.ndarray:
        """bool (H, W): cells believed free (l <= l_free)."""
        return self.logodds <= np.float32(self.config.l_free)

    def known(self) -> np.ndarray:
        """bool (H, W): cells believed occupied or free."""
        return self.occupied() | self.free()

    def to_occupancy_grid(self) -> np.ndarray:
        """int8 (H, W) in the ROS nav_msgs/OccupancyGrid convention, rows as in the GridMap (row 0 = top):
        -1 unknown, else round(100 p) with p = 1 / (1 + exp(-l)). (ROS's own data starts at the bottom
        row: flip rows when publishing.)"""
        p = 1.0 / (1.0 + np.exp(-self.logodds.astype(np.float64)))
        grid = np.rint(100.0 * p).astype(np.int8)
        grid[~self.known()] = -1
        return grid


def merge(maps: list[np.ndarray]) -> np.ndarray:
    """Elementwise the log-odds with the largest |l| (ties: the larger l), float32.

    Robots in contact exchange whole maps again and again; summing would count evidence already
    shared once per exchange. Taking the most confident value is idempotent, commutative and
    associative (a max under the total order (|l|, l)), so a team gets the same map whatever the
    order or repetition of its exchanges.
    """
    need(isinstance(maps, list | tuple) and len(maps) > 0, "maps", "a non-empty list of arrays", maps)
    arrays = [np.asarray(m, dtype=np.float32) for m in maps]
    shapes = [a.shape for a in arrays]
    need(len(shapes[0]) == 2 and len(set(shapes)) == 1, "maps", "2-D arrays of one shape", shapes)
    stack = np.stack(arrays)
    need(bool(np.isfinite(stack).all()), "maps", "finite log-odds", "non-finite values")
    mag = np.abs(stack)
    top = mag.max(axis=0)
    return np.where(mag == top, stack, np.float32(-np.inf)).max(axis=0)
