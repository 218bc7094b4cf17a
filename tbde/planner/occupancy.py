"""A robot's map as ROS publishes it (``nav_msgs/OccupancyGrid``), and its conversion to the world's encoding.

ROS stores ``data`` row-major from the map origin: index ``iy * width + ix``, ``iy`` growing with y.
The world's grids are images (row 0 at the top, the largest y), so a grid's rows are flipped on the
way in: cell (row, col) of the world is (ix = col, iy = height - 1 - row) of the message.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from tbde.config import need
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN


def is_integer(value) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def is_real(value) -> bool:
    """A Python or numpy real number (integers included), not a bool or a str."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


#: The coarsest map the planner takes, in m per cell (the methods compute areas: a cell of 1e300 m overflows).
MAX_RESOLUTION_M = 1000.0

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
        for name in ("width", "height"):
            value = getattr(self, name)
            need(is_integer(value) and value >= 3, f"grid.{name}", "an integer >= 3 (not a bool)", value)
        need(is_real(self.resolution) and 0 < self.resolution <= MAX_RESOLUTION_M, "grid.resolution",
             f"a number in (0, {MAX_RESOLUTION_M:g}] (m per cell; not a bool or str)", self.resolution)
        origin = self.origin
        need(isinstance(origin, tuple | list | np.ndarray) and len(origin) == 2
             and all(is_real(v) and math.isfinite(v) for v in origin), "grid.origin",
             "2 finite numbers (x, y) in metres (not bools or strs)", origin)
        origin = (float(origin[0]), float(origin[1]))
        res, height, width = float(self.resolution), int(self.height), int(self.width)
        # Metres must address cells: the map's farthest corner within 2**40 cells of (0, 0), where a float64
        # coordinate still resolves a 1/4000 of a cell.
        span = max(abs(origin[0]), abs(origin[1])) + max(width, height) * res
        need(math.isfinite(span) and span <= 2.0**40 * res, "grid.origin",
             f"within 2**40 cells of (0, 0) at resolution {res} m (so that metres address cells)", origin)
        try:
            data = np.asarray(self.data)
        except (TypeError, ValueError):  # ragged lists
            data = None
        need(data is not None, "grid.data", "an array of integers", f"a ragged {type(self.data).__name__}")
        need(data.dtype.kind in "iu", "grid.data", "integers (int8: -1 unknown, 0..100)",
             f"dtype {data.dtype}")
        need(data.shape in ((height * width,), (height, width)), "grid.data",
             f"flat ({height * width},) or (height, width) = ({height}, {width}) in the ROS order",
             f"shape {data.shape}")
        bad = (data < -1) | (data > 100)
        need(not bad.any(), "grid.data", "-1 (unknown) or 0..100", f"{int(bad.sum())} values outside, "
             f"e.g. {int(data[bad].flat[0]) if bad.any() else None}")
        object.__setattr__(self, "data", data.reshape(height, width).astype(np.int8))
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "height", height)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "origin", origin)

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.height), int(self.width))

    def same_frame(self, other: OccupancyGrid) -> bool:
        """Same shape, resolution (to 1e-6 relative, a float32 round trip) and origin (to 1e-6 cell)."""
        return (self.shape == other.shape and math.isclose(self.resolution, other.resolution, rel_tol=1e-6)
                and all(abs(a - b) <= 1e-6 * self.resolution for a, b in zip(self.origin, other.origin,
                                                                               strict=True)))

    def frame(self) -> str:
        """The frame in words, for messages."""
        return f"shape {self.shape}, resolution {self.resolution} m, origin {self.origin}"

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

    def contains(self, xy) -> np.ndarray:
        """bool (...): which points ``xy`` (..., 2) in metres lie in the map (False where not finite); the
        points whose `cells_of` is a cell of the map, computed without casting far points to integers."""
        xy = np.asarray(xy, dtype=np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            fx = (xy[..., 0] - self.origin[0]) / self.resolution
            fy = (xy[..., 1] - self.origin[1]) / self.resolution
            return (fx >= 0) & (fx < self.width) & (fy >= 0) & (fy < self.height)

    def extent(self) -> str:
        """The map's extent in metres, for messages."""
        x0, y0 = self.origin
        return (f"x in [{x0}, {x0 + self.width * self.resolution}), "
                f"y in [{y0}, {y0 + self.height * self.resolution})")

    def cell_of(self, xy) -> tuple[int, int]:
        """The world's (row, col) of the cell holding the point (x, y) in metres."""
        r, c = self.cells_of(np.asarray(xy, dtype=np.float64)[:2])
        return int(r), int(c)

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        """(x, y) in metres of the centre of the world's cell (row, col)."""
        return (self.origin[0] + (col + 0.5) * self.resolution,
                self.origin[1] + (self.height - 1 - row + 0.5) * self.resolution)
