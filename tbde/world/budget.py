"""The memory a world needs, checked before it is built: a map too large for this machine is refused
with the figure and the settings to change, not a MemoryError traceback half-way through.

Measured (tracemalloc, peak over a nearest-frontier episode, 1000 x 1000 cells): about 170 B per cell
and 50 B per cell per robot (the ground truth, every robot's map, tiles, planner and coverage arrays).
The estimate rounds both up, so a world it admits fits with room for the method and the process.
"""

from __future__ import annotations

import os

from tbde.config import ConfigError

BYTES_PER_CELL = 256
BYTES_PER_CELL_PER_ROBOT = 64


def world_bytes(shape: tuple[int, int], n_robots: int, ticks: int = 0) -> int:
    """The estimated peak memory of one world of ``shape`` cells and ``n_robots`` robots, with its
    per-tick records (progress and every robot's trail, 8 B each) for up to ``ticks`` ticks."""
    cells = int(shape[0]) * int(shape[1])
    per_cell = BYTES_PER_CELL + BYTES_PER_CELL_PER_ROBOT * int(n_robots)
    return cells * per_cell + 8 * (int(n_robots) + 1) * int(ticks)


def available_bytes() -> int | None:
    """Memory this machine can still give (MemAvailable), or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_world_memory(shape: tuple[int, int], n_robots: int, copies: int = 1, what: str = "the map",
                       settings: str = "a smaller map or fewer robots", ticks: int = 0) -> None:
    """Raise ConfigError if ``copies`` worlds of this size (one per worker) cannot fit in memory."""
    need_b = world_bytes(shape, n_robots, ticks) * max(1, int(copies))
    if ticks:
        settings += ", or a shorter env.max_time_s"
        what += f" over {ticks} ticks"
    have = available_bytes()
    if have is None or need_b <= have:
        return
    per = f" ({copies} at once, one per worker)" if copies > 1 else ""
    robots = f"{n_robots} robot" + ("s" if n_robots != 1 else "")
    raise ConfigError(
        f"{what} ({shape[0]} x {shape[1]} cells, {robots}) needs about {_gb(need_b)} of memory{per}; "
        f"this machine has {_gb(have)} available: use {settings}")


def _gb(n: int) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"
