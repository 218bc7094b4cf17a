"""A robot's map as ROS publishes it (``nav_msgs/OccupancyGrid``), and its conversion to the world's encoding.

ROS stores ``data`` row-major from the map origin: index ``iy * width + ix``, ``iy`` growing with y.
The world's grids are images (row 0 at the top, the largest y), so a grid's rows are flipped on the
way in: cell (row, col) of the world is (ix = col, iy = height - 1 - row) of the message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.config import need

#: ROS map_server's defaults: occupied above 0.65, free below 0.196 (as percentages).
OCCUPIED_THRESHOLD = 65
FREE_THRESHOLD = 19


@dataclass(frozen=True)
class OccupancyGrid:
    """``data``: int8 (height, width) or flat (height * width,) in the ROS order, -1 unknown, 0..100 the
    occupancy probability in percent; ``resolution`` m per cell; ``origin`` (x, y) in metres of the corner
    of cell (ix 0, iy 0). The map frame must not be rotated (yaw 0), as a merged team map usually is."""

    data: np.ndarray
    width: int
    height: int
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        need(isinstance(self.width, int | np.integer) and self.width >= 3, "grid.width", "an integer >= 3",
             self.width)
        need(isinstance(self.height, int | np.integer) and self.height >= 3, "grid.height", "an integer >= 3",
             self.height)
        res_ok = isinstance(self.resolution, int | float) and math.isfinite(self.resolution)
        need(res_ok and self.resolution > 0, "grid.resolution", "a finite number > 0 (m per cell)",
             self.resolution)
        origin = tuple(float(v) for v in self.origin)
        need(len(origin) == 2 and all(math.isfinite(v) for v in origin), "grid.origin",
             "2 finite numbers (x, y)", self.origin)
        data = np.asarray(self.data)
        need(data.size == self.width * self.height, "grid.data",
             f"height * width = {self.height * self.width} values ({self.height} x {self.width})",
             f"{data.size} values of shape {data.shape}")
        need(data.dtype.kind in "iu", "grid.data", "integers (int8: -1 unknown, 0..100)",
             f"dtype {data.dtype}")
        bad = (data < -1) | (data > 100)
        need(not bad.any(), "grid.data", "-1 (unknown) or 0..100", f"{int(bad.sum())} values outside, "
             f"e.g. {int(data[bad].flat[0]) if bad.any() else None}")
        object.__setattr__(self, "data", data.reshape(self.height, self.width).astype(np.int8))
        object.__setattr__(self, "origin", origin)

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.height), int(self.width))

    def same_frame(self, other: OccupancyGrid) -> bool:
        return (self.shape == other.shape and math.isclose(self.resolution, other.resolution)
                and np.allclose(self.origin, other.origin))

    def known_map(self, occupied_threshold: int = OCCUPIED_THRESHOLD, free_threshold: int = FREE_THRESHOLD
                  ) -> np.ndarray:
        """uint8 (height, width) in the world's encoding and row order: obstacle at >= occupied_threshold,
        free at <= free_threshold, unknown otherwise (and at -1)."""
        image = self.data[::-1]
        out = np.full(image.shape, UNKNOWN, dtype=np.uint8)
        out[(image >= 0) & (image <= free_threshold)] = FREE
        out[image >= occupied_threshold] = OBSTACLE
        return out

    @classmethod
    def from_known_map(cls, known: np.ndarray, resolution: float, origin=(0.0, 0.0)) -> OccupancyGrid:
        """The message of a map in the world's encoding (free 0, obstacle 100, unknown -1)."""
        known = np.asarray(known)
        data = np.full(known.shape, -1, dtype=np.int8)
        data[known == FREE] = 0
        data[known == OBSTACLE] = 100
        return cls(data[::-1].copy(), known.shape[1], known.shape[0], float(resolution), tuple(origin))

    # ---------------------------------------------------------------- frames
    def cells_of(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """int64 (rows, cols), in the world's row order, of the cells holding the points ``xy`` (..., 2) in
        metres (outside the map where the points are)."""
        xy = np.asarray(xy, dtype=np.float64)
        ix = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return self.height - 1 - iy, ix

    def cell_of(self, xy) -> tuple[int, int]:
        """The world's (row, col) of the cell holding the point (x, y) in metres."""
        r, c = self.cells_of(np.asarray(xy, dtype=np.float64)[:2])
        return int(r), int(c)

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        """(x, y) in metres of the centre of the world's cell (row, col)."""
        return (self.origin[0] + (col + 0.5) * self.resolution,
                self.origin[1] + (self.height - 1 - row + 0.5) * self.resolution)
